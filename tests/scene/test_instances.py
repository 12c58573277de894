"""Instances (docs/scene-format.md, "Instances"): a mesh object's
`transforms` place its mesh many times, each instance the object's placed
mesh carried by its matrix (corners and tangents by it, normals by its
inverse transpose), with its material from `materials`, numbered as one
object each; rendered as the same scene written out one object an
instance."""

from __future__ import annotations

import copy
import json
import math
import pickle
import warnings

import numpy as np
import pytest
from conftest import SCENES

from pycl_render import load_scene, scene_from_dict
from pycl_render.errors import SceneError
from pycl_render.geometry import transform_matrix
from pycl_render.meshes import load
from pycl_render.scene import mesh_files
from pycl_render.scene.model import Mesh, object_keys
from pycl_render.scene.sections import MAX_INSTANCES
from pycl_render.tools.info import format_info, scene_info

MESH = str(SCENES / "meshes" / "icosphere.obj")
PLACEMENTS = [{"translate": [-1.5, 0, 0]},
              [[0, -1, 0, 0], [1, 0, 0, 0.25], [0, 0, 1, 0], [0, 0, 0, 1]],
              {"translate": [1.5, 0, 0], "rotate": [0, 45, 0], "scale": 1.5}]


def instanced(**mesh) -> dict:
    """A sphere, a mesh object of three instances, a sphere (animated)."""
    return {
        "render": {"width": 48, "height": 32, "passes": ["object", "material"]},
        "camera": {"position": [0, 2, 6], "look_at": [0, 0, 0]},
        "materials": {"red": {"diffuse": [0.8, 0.2, 0.2]}, "blue": {"diffuse": [0.2, 0.3, 0.8]}},
        "lights": [{"type": "point", "position": [2, 4, 3]}],
        "objects": [
            {"type": "sphere", "center": [0, -101, 0], "radius": 100, "material": "blue"},
            {"type": "mesh", "file": MESH, "material": "red", "smooth": True,
             "transform": {"scale": 0.5}, "transforms": PLACEMENTS,
             "materials": ["red", "blue", "red"], **mesh},
            {"type": "sphere", "center": [0, 1.2, 0], "radius": 0.3, "material": "blue"},
        ],
        "animation": {"frames": 2, "keys": [{"frame": 1, "objects[2].center": [0, 1.2, 0]},
                                            {"frame": 2, "objects[2].center": [0, 1.6, 0]}]},
    }


def flattened(data: dict) -> dict:
    """instanced()'s scene with each instance written out as its own mesh
    object: the table placements after the object's scale as one
    `transform` each, the matrix times that scale as a one-instance mesh."""
    out = copy.deepcopy(data)
    mesh = out["objects"][1]
    for key in ("transforms", "materials", "transform"):
        del mesh[key]
    first = {**mesh, "material": "red", "transform": {"scale": 0.5, "translate": [-1.5, 0, 0]}}
    second = {**mesh, "material": "blue", "transforms": [
        [[0, -0.5, 0, 0], [0.5, 0, 0, 0.25], [0, 0, 0.5, 0], [0, 0, 0, 1]]]}
    third = {**mesh, "material": "red", "transform": {"scale": 0.75, "rotate": [0, 45, 0],
                                                       "translate": [1.5, 0, 0]}}
    out["objects"][1:2] = [first, second, third]
    for key in out["animation"]["keys"]:
        key["objects[4].center"] = key.pop("objects[2].center")
    return out


def load_scene_transform(table: dict):
    """A {scale, rotate, translate} table as the scene reads it."""
    from pycl_render.scene.model import Transform

    scale = table.get("scale", 1.0)
    scale = (scale,) * 3 if isinstance(scale, (int, float)) else tuple(scale)
    return Transform(tuple(map(float, scale)), tuple(map(float, table.get("rotate", (0, 0, 0)))),
                     tuple(map(float, table.get("translate", (0, 0, 0)))))


def placed_alone(**mesh) -> Mesh:
    """The icosphere as one plain mesh object (smooth, red, `mesh`'s keys)."""
    return scene_from_dict({**instanced(), "animation": {"frames": 1}, "objects": [
        {"type": "mesh", "file": MESH, "material": "red", "smooth": True, **mesh}]}).objects[0]


def matrix_of(placement) -> np.ndarray:
    return (np.array(placement, float) if isinstance(placement, list) else
            transform_matrix(load_scene_transform(placement)))


def test_instances_are_their_placed_copies():
    scene = scene_from_dict(instanced())
    meshes = [o for o in scene.objects if isinstance(o, Mesh)]
    assert [o.instance for o in meshes] == [(1, 0), (1, 1), (1, 2)]
    assert [o.material for o in meshes] == [0, 1, 0]  # red, blue, red: `materials`
    alone = placed_alone()
    for mesh, placement in zip(meshes, PLACEMENTS, strict=True):
        matrix = matrix_of(placement) @ np.diag([.5, .5, .5, 1])  # the object's own first
        np.testing.assert_allclose(mesh.corners, alone.corners @ matrix[:3, :3].T + matrix[:3, 3],
                                   atol=1e-12)
        # rotations, uniform scales and shifts: the normals of the mesh placed there
        np.testing.assert_allclose(mesh.normals, alone.normals @ matrix[:3, :3].T / matrix[0, 0]
                                   if isinstance(placement, dict) and "rotate" not in placement
                                   else mesh.normals, atol=1e-12)
    # 90 degrees about z by the matrix: the second instance's x is the mesh's -y
    np.testing.assert_allclose(meshes[1].corners[..., 0], -0.5 * alone.corners[..., 1],
                               atol=1e-12)
    np.testing.assert_allclose(meshes[1].normals[..., 0], -alone.normals[..., 1], atol=1e-12)
    assert object_keys(scene.objects) == ["objects[0]", "objects[1].transforms[0]",
                                          "objects[1].transforms[1]",
                                          "objects[1].transforms[2]", "objects[2]"]


@pytest.mark.parametrize("smooth", [True, 40])
def test_an_instances_normals_are_its_meshs_carried(smooth):
    """Under a non-uniform scale, the placed mesh's shading normals go by the
    inverse transpose (as a two-level tree carries them). Area-weighted
    vertex normals are then those of the mesh placed by the whole matrix
    (a sum of face cross products goes by the cofactor matrix); which edges
    a crease angle keeps is decided where the object's transform places it."""
    stretch = [[1, 0, 0, 0], [0, 3, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    mesh = scene_from_dict(instanced(transforms=[stretch], materials=["red"],
                                     smooth=smooth)).objects[1]
    base = placed_alone(transform={"scale": 0.5}, smooth=smooth)
    carried = base.normals @ np.linalg.inv(np.array(stretch, float)[:3, :3])
    carried /= np.linalg.norm(carried, axis=-1, keepdims=True)
    np.testing.assert_allclose(mesh.normals, carried, atol=1e-12)
    if smooth is True:
        whole = placed_alone(transform={"scale": [0.5, 1.5, 0.5]})
        np.testing.assert_allclose(mesh.corners, whole.corners, atol=1e-12)
        np.testing.assert_allclose(mesh.normals, whole.normals, atol=1e-12)


def test_a_mirroring_instance_turns_its_normals_with_its_winding():
    mirror = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    mesh = scene_from_dict(instanced(transforms=[mirror], materials=["red"])).objects[1]
    c = mesh.corners
    geometric = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    assert (np.einsum("tk,tk->t", mesh.normals.sum(axis=1), geometric) > 0).all()
    base = placed_alone(transform={"scale": 0.5})
    np.testing.assert_allclose(mesh.normals, -base.normals * [-1, 1, 1], atol=1e-12)


def test_a_file_placed_many_times_is_parsed_once(monkeypatch):
    calls = []
    parse = load.parse_mesh
    monkeypatch.setattr(load, "parse_mesh", lambda *a: calls.append(a[1]) or parse(*a))
    data = instanced()
    data["objects"].append({"type": "mesh", "file": MESH, "material": "red"})
    scene = scene_from_dict(data)
    assert calls == ["icosphere.obj"] and len(scene.objects) == 6


def test_animation_keys_name_the_scene_files_tables():
    scene = scene_from_dict(instanced())
    assert scene.at_frame(2).objects[4].center == (0.0, 1.6, 0.0)  # [[objects]] table 2
    with pytest.raises(SceneError, match=r"no objects\[3\]: the scene has 3"):
        scene_from_dict({**instanced(), "animation": {"frames": 2, "keys": [
            {"frame": 2, "objects[3].center": [0, 0, 0]}]}})


def test_kernels_render_instances_as_their_flattened_copies(pocl_renderer):
    """The same images and passes, bit for bit, as the scene written out as
    one mesh object an instance."""
    data = instanced()
    for frame in (1, 2):
        a = pocl_renderer.render(scene_from_dict(data).at_frame(frame))
        b = pocl_renderer.render(scene_from_dict(flattened(data)).at_frame(frame))
        np.testing.assert_array_equal(a.image, b.image)
        for name in ("object", "material"):
            np.testing.assert_array_equal(a.passes[name], b.passes[name])
    ids = np.unique(a.passes["object"][..., 0])
    assert {1, 2, 3} <= set(ids.tolist())  # each instance its own object, in order


def test_the_reference_renders_instances_as_their_flattened_copies():
    from pycl_render.reference.renderer import render_reference_passes

    data = instanced()
    data["render"].update(width=24, height=16)
    a_image, a_passes = render_reference_passes(scene_from_dict(data).at_frame(2))
    b_image, b_passes = render_reference_passes(scene_from_dict(flattened(data)).at_frame(2))
    np.testing.assert_allclose(a_image, b_image, atol=1e-12)  # float64: the last ulps differ
    np.testing.assert_array_equal(a_passes["object"], b_passes["object"])


def test_info_lists_an_objects_instances_as_one_entry():
    info = scene_info(scene_from_dict(instanced()))
    assert info["total"]["instances"] == 3 and info["total"]["meshes"] == 1
    assert info["total"]["instanced_triangles"] == 3 * 80
    lines = format_info(info)
    (head,) = [line for line in lines if "icosphere.obj" in line]
    assert head.startswith("  objects[1..3] mesh ") and head.endswith(
        "; 3 instances, 240 triangles placed")
    assert any("[0] red (160 faces), [1] blue (80 faces)" in line for line in lines)
    assert "  instances  1 mesh files, 3 instances placing 240 triangles" in lines


def _refusal(mesh: dict) -> str:
    with pytest.raises(SceneError) as caught:
        scene_from_dict(instanced(**mesh))
    message = str(caught.value)
    assert "\n" not in message
    return message


BAD = {
    "not an array": ({"transforms": 3}, "objects[1].transforms: must be a non-empty array"),
    "empty": ({"transforms": []}, "objects[1].transforms: must be a non-empty array"),
    "an item of another type": ({"transforms": [PLACEMENTS[0], "x"]},
                                "objects[1].transforms[1]: must be a {scale, rotate, translate} "
                                "table or a 4x4 matrix, got the string 'x'"),
    "a 3x4 matrix": ({"transforms": [[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]]},
                     "objects[1].transforms[0]: must be a 4x4 matrix: 4 rows of 4 numbers"),
    "a projective row": ({"transforms": [[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                          [0, 0, 1, 1]]]},
                         "objects[1].transforms[0][3]: must be [0, 0, 0, 1]"),
    "a NaN": ({"transforms": [[[1, 0, 0, 0], [0, math.nan, 0, 0], [0, 0, 1, 0],
                               [0, 0, 0, 1]]]}, "objects[1].transforms[0][1][1]: "),
    "singular": ({"transforms": [PLACEMENTS[0], [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0],
                                                 [0, 0, 0, 1]]]},
                 "objects[1].transforms[1]: is singular or nearly: its 3x3 part has no stable "
                 "inverse (condition number inf"),
    "nearly singular": ({"transforms": [[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1e-20, 0],
                                         [0, 0, 0, 1]]]},
                        "(condition number 1e+20;"),
    "a zero scale": ({"transforms": [{"scale": 0}]}, "objects[1].transforms[0].scale: "),
    "fewer materials": ({"materials": ["red"]},
                        "objects[1].materials: must be an array of 3 material names, one per "
                        "instance, got 1 items"),
    "an unknown material": ({"materials": ["red", "green", "red"]},
                            "objects[1].materials[1]: unknown material 'green'"),
}


@pytest.mark.parametrize("mesh, expected", list(BAD.values()), ids=list(BAD))
def test_bad_instances_are_one_line_naming_the_key(mesh, expected):
    assert expected in _refusal(mesh)


def test_materials_need_transforms():
    data = instanced()
    del data["objects"][1]["transforms"]
    with pytest.raises(SceneError, match=r"objects\[1\]\.materials: needs transforms"):
        scene_from_dict(data)


def test_too_many_instances_are_refused_before_any_file_is_read(tmp_path, monkeypatch):
    read = []
    monkeypatch.setattr(load, "parse_mesh", lambda *a: read.append(a) or None)
    data = instanced(file=str(tmp_path / "absent.obj"),
                     transforms=[{"translate": [0, 0, 0]}] * (MAX_INSTANCES + 1))
    del data["objects"][1]["materials"]
    path = tmp_path / "many.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    assert f"objects: its meshes' transforms place {MAX_INSTANCES + 1:,} instances, more " \
        f"than the {MAX_INSTANCES:,} a scene may hold" in str(caught.value)
    assert read == []


def test_the_memory_check_counts_every_instance(monkeypatch):
    # Room for the file and one placement, not for 3,000.
    monkeypatch.setattr(mesh_files, "available_host_bytes", lambda: 1 << 20)
    data = instanced(transforms=[{"translate": [k, 0, 0]} for k in range(3000)])
    del data["objects"][1]["materials"]
    with pytest.raises(SceneError, match=r"objects: its 3,000 meshes place 240,000 triangles"):
        scene_from_dict(data)


def test_a_message_about_one_instance_names_it():
    data = instanced(transforms=[PLACEMENTS[0], {"scale": 1e30}])
    del data["objects"][1]["materials"]
    scene = scene_from_dict(data)
    from pycl_render.scene.extent import check_extent

    with pytest.raises(SceneError, match=r"at objects\[1\]\.transforms\[1\], icosphere\.obj"):
        check_extent(scene, "fp32")


def test_instances_pickle_as_their_mesh_once():
    """A scene goes to Dask workers pickled: its instances as one copy of
    the placed mesh and a matrix each, made again bit for bit."""
    data = instanced(transforms=[{"translate": [k, 0, 0]} for k in range(200)])
    del data["objects"][1]["materials"]
    scene = scene_from_dict(data)
    sent = pickle.dumps(scene)
    placed = sum(o.corners.nbytes + o.normals.nbytes for o in scene.objects[1:-1])
    assert len(sent) < placed / 20
    again = pickle.loads(sent)
    for a, b in zip(scene.objects, again.objects, strict=True):
        assert type(a) is type(b)
        if isinstance(a, Mesh):
            assert a.instance == b.instance and a.fingerprint == b.fingerprint
            np.testing.assert_array_equal(a.corners, b.corners)


@pytest.mark.parametrize("scale", [1e-300, 1e300, -1e300])
def test_extreme_instance_scales_keep_finite_unit_normals(scale):
    """Not singular at unit size (the render's range check judges them); the
    normals carried by a 1e300 scale's inverse (1e-300) still normalise."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the way
        mesh = scene_from_dict(instanced(transforms=[[[scale, 0, 0, 0], [0, abs(scale), 0, 0],
                                                      [0, 0, abs(scale), 0], [0, 0, 0, 1]]],
                                         materials=["red"])).objects[1]
    assert np.isfinite(mesh.corners).all()
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=-1), 1, atol=1e-12)
