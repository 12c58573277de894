"""Everything that talks to OpenCL, and the only layer that imports
pyopencl: the devices and their probe, the choice of a device, programs,
the timeline of device operations, counters, and the renderer split by
role (session: uploads and caches; rays: ray queries; frame and renderer:
frames)."""
