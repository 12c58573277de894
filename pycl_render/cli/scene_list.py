"""The scenes that `info` and `validate` report on: files, folders and glob
patterns as `render` takes them (jobs.batch.expand_inputs), each loaded on
its own, so that one broken scene is reported and the rest still are."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from ..errors import SceneError, UserError
from ..jobs.batch import expand_inputs
from ..scene.load import load_scene
from ..scene.model import Scene
from ..text import printable, quoted
from . import options


def each_scene(args: argparse.Namespace, check: Callable[[Scene], None] | None = None
               ) -> Iterator[tuple[Path | str, Scene | None]]:
    """(name, scene) for every scene `args.scenes` names, in order; (name,
    None) for each that is broken (its error printed on stderr) or names
    nothing. `check` runs after loading; its SceneError counts as broken."""
    paths, nothing = expand_inputs(args.scenes)
    for item, why in nothing:
        print(f"{quoted(item, 200)}: {why}", file=sys.stderr)
        yield item, None
    policy = options.read_policy(args)
    for path in paths:
        try:
            scene = load_scene(path, policy)
            if check is not None:
                check(scene)
        except (SceneError, UserError) as exc:
            print(printable(exc), file=sys.stderr)
            yield path, None
            continue
        yield path, scene
