"""planner/mandrel_io.py: user mandrels in soup formats, units, seating and validation."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from planner.mandrel_io import MAX_FACES, MandrelPlacement, load_mandrel
from twin.model.cell import Cell
from twin.model.errors import MeshError


def _box_mm() -> trimesh.Trimesh:
    return trimesh.creation.box(extents=(80.0, 60.0, 200.0))  # [mm], centred on the origin


def _export(mesh: trimesh.Trimesh, kind: str) -> bytes:
    if kind == "glb":
        return trimesh.Scene(mesh).export(file_type="glb")
    out = mesh.export(file_type=kind)
    return out if isinstance(out, bytes) else out.encode()


@pytest.mark.parametrize("kind", ["stl", "obj", "ply", "glb"])
def test_each_format_loads_scaled_and_seated(cell: Cell, kind: str) -> None:
    """A 80 x 60 x 200 mm box in mm loads as metres, centred on the axis and sitting on the chuck."""
    lm = load_mandrel(_export(_box_mm(), kind), f"part.{kind}", cell, MandrelPlacement(units="mm"))
    lo, hi = lm.mandrel.mesh.bounds
    np.testing.assert_allclose(hi - lo, [0.08, 0.06, 0.2], atol=1e-6)
    np.testing.assert_allclose((lo + hi)[:2] / 2, 0.0, atol=1e-9)
    assert lo[2] == pytest.approx(cell.mandrel_seat_z_m)
    assert lm.warnings == []


def test_metres_and_offset(cell: Cell) -> None:
    """units='m' takes the numbers as metres; the offset shifts the seated part."""
    m = trimesh.creation.box(extents=(0.08, 0.06, 0.2))
    lm = load_mandrel(
        _export(m, "stl"), "p.stl", cell, MandrelPlacement(units="m", offset_m=(0.01, 0.0, 0.0))
    )
    lo, hi = lm.mandrel.mesh.bounds
    assert (lo[0] + hi[0]) / 2 == pytest.approx(0.01)


def test_not_watertight_is_a_warning(cell: Cell) -> None:
    """A box with a face removed loads, with a 'not watertight' warning."""
    m = _box_mm()
    m = trimesh.Trimesh(m.vertices, m.faces[:-1], process=False)
    lm = load_mandrel(_export(m, "stl"), "open.stl", cell)
    assert any("not watertight" in w for w in lm.warnings)


@pytest.mark.parametrize(
    ("data", "name", "units", "match"),
    [
        (b"", "e.stl", "mm", "the file is empty"),
        (
            b"this is not a mesh at all \x00\x01\x02" * 10,
            "g.stl",
            "mm",
            r"g.stl: (cannot read it as STL|no triangles)",
        ),
        (b"solid x\nendsolid x\n", "empty.stl", "mm", "no triangles"),
        (
            b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n",
            "n.obj",
            "mm",
            r"(NaN or infinity|cannot read|no triangles)",
        ),
        (None, "tiny.stl", "m", r"check the units"),
        (None, "huge.stl", "mm_huge", r"check the units"),
        (
            b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
            "line.obj",
            "m",
            r"(degenerate|no triangles|flat)",
        ),
        (b"xx", "part.step", "mm", r"unknown mesh format '.step'"),
        (
            b"v 0 0 0\nv 100 0 0\nv 0 100 0\nf 1 2 99999\n",
            "badidx.obj",
            "mm",
            r"a face names vertex 99999 \(counting from 1\), but the file has 3 vertices",
        ),
    ],
)
def test_bad_meshes_raise_a_clear_mesh_error(
    cell: Cell, data: bytes | None, name: str, units: str, match: str
) -> None:
    """Empty, garbage, non-finite, wrong-units, degenerate and unknown files raise MeshError naming the file."""
    if data is None:
        scale = 1e-5 if units == "m" else 100.0  # a 0.8 mm part read as metres, an 8 m one as mm
        data = _export(_box_mm().apply_scale(scale), "stl")
        units = "m" if units == "m" else "mm"
    with pytest.raises(MeshError, match=match) as e:
        load_mandrel(data, name, cell, MandrelPlacement(units=units))
    assert name in str(e.value)


def test_too_many_faces_is_refused(cell: Cell) -> None:
    """A mesh over the face limit is refused before anything else is done with it."""
    ball = trimesh.creation.icosphere(subdivisions=7, radius=50.0)
    m = trimesh.util.concatenate([ball, ball.copy().apply_translation([120.0, 0, 0])])
    assert len(m.faces) > MAX_FACES
    with pytest.raises(MeshError, match="triangles exceed the limit"):
        load_mandrel(_export(m, "stl"), "s.stl", cell)


def test_bad_units_are_refused() -> None:
    """Units other than mm and m are a MeshError."""
    with pytest.raises(MeshError, match="'mm' or 'm'"):
        MandrelPlacement(units="inch")


def test_loaded_part_mounts_in_the_plant(cell: Cell) -> None:
    """A loaded mandrel goes on the plant's chuck and blocks a ray through it."""
    from twin.plant.plant import Plant

    lm = load_mandrel(_export(_box_mm(), "stl"), "box.stl", cell)
    with Plant(cell, lm.mandrel.mesh) as plant:
        c = plant.T_pb_ref()[:3, 3] + [0, 0, 0.2]
        assert plant.ray_test([c + [0, -0.5, 0]], [c]).body == ["mandrel"]
    _ = io


def test_a_flat_square_is_not_a_mandrel(cell: Cell) -> None:
    """Two triangles making a 100 x 100 mm square are refused as flat (no volume)."""
    square = trimesh.Trimesh(
        [[0, 0, 0], [100, 0, 0], [100, 100, 0], [0, 100, 0]], [[0, 1, 2], [0, 2, 3]], process=False
    )
    with pytest.raises(MeshError, match=r"sq.stl: the mesh is flat .* thinner than 1 mm"):
        load_mandrel(_export(square, "stl"), "sq.stl", cell, MandrelPlacement(units="mm"))


def test_the_limits_are_pybullets_a_mesh_at_them_mounts_and_one_vertex_more_is_refused(
    cell: Cell,
) -> None:
    """A part of 163,840 triangles (under both limits) loads and mounts on the plant's chuck; a
    part of more vertices than pybullet's mesh shape takes is refused by the loader in words (it
    raised inside pybullet, under the old limit of 400,000 triangles)."""
    from planner.mandrel_io import MAX_VERTICES
    from twin.plant.plant import Plant

    ball = trimesh.creation.icosphere(subdivisions=6, radius=40.0)
    two = trimesh.util.concatenate([ball, ball.copy().apply_translation([90.0, 0, 0])])
    assert len(two.faces) <= MAX_FACES and len(two.vertices) <= MAX_VERTICES
    loaded = load_mandrel(_export(two, "stl"), "two.stl", cell)
    plant = Plant(cell, loaded.mandrel.mesh)
    plant.close()
    # A soup of 50,000 separate small triangles: 150,000 corners that no merging can share.
    rng = np.random.default_rng(3)
    corners = rng.uniform(0.0, 100.0, (50_000, 1, 3)) + rng.uniform(0.0, 2.0, (50_000, 3, 3))
    soup = trimesh.Trimesh(corners.reshape(-1, 3), np.arange(150_000).reshape(-1, 3), process=False)
    assert len(soup.vertices) > MAX_VERTICES
    with pytest.raises(MeshError, match="vertices exceed the limit of 131072; decimate"):
        load_mandrel(_export(soup, "obj"), "soup.obj", cell)
