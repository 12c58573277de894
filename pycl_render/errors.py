"""Errors a user can cause; the CLI prints their message in one line and exits 2."""

from .scene import SceneError


class UserError(Exception):
    """A mistake in how the tool was asked to run (device, option, output path)."""


__all__ = ["SceneError", "UserError"]
