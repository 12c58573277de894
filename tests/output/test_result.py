"""A RenderResult shows itself and saves itself as the CLI writes its
outputs: the same bytes, passes and camera metadata included."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import base_scene

from pycl_render import RenderResult, scene_from_dict
from pycl_render.cli import main
from pycl_render.reference.renderer import ReferenceRenderer


@pytest.fixture
def scene_file(tmp_path):
    import json

    path = tmp_path / "ball.json"
    path.write_text(json.dumps(base_scene(width=12, height=8, passes=["depth", "object"])))
    return path


def test_the_notebook_picture_is_the_cli_png(tmp_path, scene_file):
    from pycl_render import load_scene

    assert main(["render", str(scene_file), "-o", str(tmp_path / "cli.png"), "--reference",
                 "-q"]) == 0
    result = ReferenceRenderer().render(load_scene(scene_file))
    assert result._repr_png_() == (tmp_path / "cli.png").read_bytes()


def test_save_writes_what_the_cli_writes(tmp_path, scene_file):
    from pycl_render import load_scene

    for folder in ("cli", "py"):
        (tmp_path / folder).mkdir()
    assert main(["render", str(scene_file), "-o", str(tmp_path / "cli" / "ball.npy"),
                 "--reference", "-q"]) == 0
    ReferenceRenderer().render(load_scene(scene_file)).save(tmp_path / "py" / "ball.npy")
    names = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert names == ["ball.camera.json", "ball.depth.npy", "ball.npy", "ball.object.npy"]
    assert names == sorted(p.name for p in (tmp_path / "py").iterdir())
    for name in names:
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()


def test_a_result_without_an_image_or_a_scene(tmp_path):
    scene = scene_from_dict(base_scene(width=4, height=2))
    streamed = ReferenceRenderer().render(scene, rows=lambda band, passes_band: None)
    with pytest.raises(ValueError, match="holds no image"):
        streamed.save(tmp_path / "x.png")
    with pytest.raises(ValueError, match="holds no image"):
        streamed._repr_png_()
    # Made by hand: no scene, so sRGB and no camera file.
    bare = RenderResult(np.full((2, 3, 3), 0.5))
    bare.save(tmp_path / "bare.png")
    assert [p.name for p in tmp_path.iterdir()] == ["bare.png"]
    assert bare._repr_png_() == (tmp_path / "bare.png").read_bytes()
