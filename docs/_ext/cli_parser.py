"""The command line's parser for the CLI reference page: pycl_render.cli's
own, with its help texts escaped for reStructuredText, which sphinx-argparse
parses them as (a glob's `*` would start emphasis). The page shows what
--help shows."""

from __future__ import annotations

import argparse

from pycl_render.cli import parser as cli_parser


def _escape(text: str | None) -> str | None:
    return None if text is None else text.replace("\\", "\\\\").replace("*", "\\*")


def _escaped(command: argparse.ArgumentParser) -> None:
    command.description = _escape(command.description)
    command.epilog = _escape(command.epilog)
    for group in command._action_groups:
        group.description = _escape(group.description)
    for action in command._actions:
        if action.help not in (None, argparse.SUPPRESS):
            action.help = _escape(action.help)
        if isinstance(action.choices, dict):  # the subcommands
            for sub in action.choices.values():
                _escaped(sub)


def parser() -> argparse.ArgumentParser:
    top = cli_parser()
    _escaped(top)
    return top
