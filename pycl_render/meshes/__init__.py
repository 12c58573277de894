"""Mesh files and what they bring (the layer above the base modules): one
registry of formats (formats.py), a reader per format giving one arrays
type (MeshArrays) or one error (MeshError), MTL materials, textures, and
the loader that places a file's triangles in the world. Knows nothing of
scenes."""
