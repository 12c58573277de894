"""The host half of kernels/: the dtypes mirroring common.h, the build
options a scene needs (Features), the BVH, the packed arrays, the tile
order, band planning and the memory estimate. NumPy only: nothing here
talks to a device."""
