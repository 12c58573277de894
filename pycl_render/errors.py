"""Errors the CLI reports in one line: the user's (exit 2), the device's
and its compiler's (exit 1).

Each may carry a `detail` (a compiler's log, the options of a build): the
CLI prints it only with --verbose or PYCL_RENDER_VERBOSE=1. Nothing here
imports from the package, so every module can raise them.
"""


class _Detailed:
    """The one-line message is the exception's text; `detail` the rest."""

    def __init__(self, message: str = "", detail: str = ""):
        super().__init__(message)
        self.detail = detail


class SceneError(ValueError):
    """A user mistake in a scene; the message is one line naming file and key."""


class UserError(_Detailed, Exception):
    """A mistake in how the tool was asked to run (device, option, output path)."""


class BuildError(_Detailed, RuntimeError):
    """An OpenCL build failed: one line naming the device and why; the
    options and the compiler's log in `detail`."""


class DeviceError(_Detailed, RuntimeError):
    """The device or its driver failed during a render (OUT_OF_RESOURCES, a
    lost device, a launch refused): one line naming the device and the error."""


class OutputError(OSError):
    """An output could not be written (full disk, no permission, ...); the
    message names the path and the OS error. The CLI exits 1."""


class DeviceWarning(UserWarning):
    """A device could not run something and the render goes on without it
    (a tile size its build or launch refused): one line naming the device;
    the CLI prints it as a warning."""


__all__ = ["BuildError", "DeviceError", "DeviceWarning", "OutputError", "SceneError",
           "UserError"]
