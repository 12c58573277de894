"""Errors the CLI reports in one line: the user's (exit 2) and the device compiler's (exit 1).

Nothing here imports from the package, so every module can raise them.
"""


class SceneError(ValueError):
    """A user mistake in a scene; the message is one line naming file and key."""


class UserError(Exception):
    """A mistake in how the tool was asked to run (device, option, output path)."""


class BuildError(RuntimeError):
    """An OpenCL build failed; carries the options and the compiler log."""


class OutputError(OSError):
    """An output could not be written (full disk, no permission, ...); the
    message names the path and the OS error. The CLI exits 1."""


__all__ = ["BuildError", "OutputError", "SceneError", "UserError"]
