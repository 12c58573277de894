"""The largest values a scene may hold, whichever file brings them (a
scene file, an MTL library, a glTF): every reader refuses or clamps to the
same bounds, so no valid scene renders to inf or NaN."""

# Colours and intensities are at most this: the shading sum of such values
# (I * kd ~ 1e24, summed over every light and 1024 samples) stays far inside
# float32's 3.4e38.
MAX_COLOUR = 1e12

# The Phong exponents (shininess n, spot falloff e) are at most this, as
# colours are: past float32's 3.4e38 an exponent would be inf, and (R.V)^inf
# at R.V = 1 (a highlight's centre, a spot's axis) NaN.
MAX_EXPONENT = 1e12

# A normal map's strength (its x and y factor: glTF normalTexture.scale, MTL
# -bm) and a bump map's height factor are at most this in size: the mapped
# normal's squared length, and a bump's derivatives times a texture's
# 16384 texels, stay far inside float32's range.
MAX_MAP_SCALE = 1e6
