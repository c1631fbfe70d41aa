"""planner/mandrel_io.py: user mandrels in soup formats, units, seating and validation."""

from __future__ import annotations

import io
import json
import os
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from planner.mandrel_io import MAX_FACES, MandrelPlacement, load_mandrel, load_mandrel_file
from tests.fuzz import bad_files
from tests.fuzz.memory import rss_around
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


# ---------------------------------------------------------------- issue 35: untrusted mesh files


_WARM = """
from planner.mandrel_io import load_mandrel
from twin.model.cell import nominal_cell
from tests.fuzz import bad_files as b
cell = nominal_cell()
load_mandrel(b.box_mesh("glb"), "box.glb", cell)
"""


def test_a_glb_instancing_bomb_is_refused_from_its_structure_and_costs_no_memory() -> None:
    """A 0.23 MiB GLB of one 10,000-triangle mesh placed by 1,000 nodes (10 M triangles once
    placed: RSS rose by 1.2 GB and stayed) is refused, counted from the file, and the process's
    resident memory is within 20 MB of where it was, at the peak too."""
    figures = rss_around(
        _WARM + "data = b.instancing_bomb()", 'load_mandrel(data, "bomb.glb", cell)'
    )
    assert "MeshError: bomb.glb: 10,000,000 triangles once its nodes' instances" in str(
        figures["message"]
    )
    assert float(figures["after_mb"]) - float(figures["before_mb"]) < 20.0, figures  # type: ignore[arg-type]
    assert float(figures["peak_mb"]) - float(figures["before_mb"]) < 20.0, figures  # type: ignore[arg-type]


def test_a_glb_s_texture_is_never_decoded() -> None:
    """A box whose texture is a PNG of 12,000 x 12,000 px loads without the texture being
    decoded (it took 0.4 s and 280 MB at its peak), so its memory stays where it was."""
    setup = _WARM + "data = b.textured_box_glb(b.png_bomb())"
    figures = rss_around(setup, 'load_mandrel(data, "tex.glb", cell); raise ValueError("loaded")')
    assert figures["message"] == "ValueError: loaded"
    assert float(figures["peak_mb"]) - float(figures["before_mb"]) < 20.0, figures  # type: ignore[arg-type]


def test_a_glb_whose_nodes_form_a_cycle_is_refused_naming_them(cell: Cell) -> None:
    """Nodes 0 and 1, each the other's child (trimesh looped to its iteration limit and raised a
    ValueError outside the loader's messages), are one MeshError naming the field and the loop."""
    with pytest.raises(MeshError) as e:
        load_mandrel(bad_files.cycle_glb(), "loop.glb", cell)
    assert str(e.value) == (
        "loop.glb, glTF field nodes[0].children: the nodes form a cycle (0 -> 1 -> 0): a node "
        "cannot be its own ancestor; fix or re-export the file"
    )


def test_a_glb_node_shared_by_parents_is_counted_once_per_path(cell: Cell) -> None:
    """Twenty levels of nodes, each with its next level as both children, place a 12-triangle
    mesh 2**20 times: refused from the count of paths, at once."""
    nodes: list[dict[str, object]] = [{"children": [i + 1, i + 1]} for i in range(20)]
    nodes.append({"mesh": 0})
    data = bad_files.mesh_glb(12, nodes, roots=[0])
    t0 = time.perf_counter()
    with pytest.raises(MeshError, match=r"12,582,912 triangles once its nodes' instances"):
        load_mandrel(data, "tree.glb", cell)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (
            lambda d: d["accessors"].append({"count": 10**9, "type": "MAT4"}),
            r"its accessors hold 16,000,[0-9,]+ numbers, over the 8,388,608",
        ),
        (
            lambda d: d["nodes"][0].update(mesh=7),
            r"nodes\[0\]\.mesh: 7 is not an index into meshes",
        ),
        (lambda d: d["accessors"][0].update(count=-1), r"accessors\[0\]\.count: -1 is not a count"),
        (lambda d: d.update(scene=3), r"glTF field scene: 3 is not an index into scenes \(1\)"),
        (
            lambda d: d["meshes"][0]["primitives"][0].update(mode=9),
            r"meshes\[0\]\.primitives\[0\]\.mode: 9 is not a primitive mode",
        ),
        (
            lambda d: d["accessors"][0].update(type=[]),
            r"accessors\[0\]\.type: \[\] is not an accessor type",
        ),
    ],
)
def test_a_glb_layout_that_points_nowhere_or_claims_too_much_is_refused_by_field(
    cell: Cell, edit: Any, match: str
) -> None:
    """A glTF layout whose accessor claims 10**9 matrices without data (trimesh would fill them
    with zeros), or whose index points past its list, is refused naming the field."""
    data = bad_files.mesh_glb(12, [{"mesh": 0}])
    doc = json.loads(data[20 : 20 + struct.unpack_from("<I", data, 12)[0]])
    edit(doc)
    with pytest.raises(MeshError, match=match) as e:
        load_mandrel(bad_files.glb(doc), "layout.glb", cell)
    assert str(e.value).startswith("layout.glb, glTF field") or "layout.glb:" in str(e.value)


def test_counts_announced_by_a_header_are_refused_before_loading(cell: Cell) -> None:
    """A PLY header announcing a billion faces, an OBJ of 600,000 vertices and one face, and a
    binary STL whose count and size agree on 200,000 faces are refused from their counts."""
    ply = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    ply += b"property float z\nelement face 1000000000\nproperty list uchar int vertex_indices\n"
    ply += b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    with pytest.raises(MeshError, match=r"h.ply, line 7 \(element face\): 1,000,000,000 triangles"):
        load_mandrel(ply, "h.ply", cell)
    obj = bad_files.many_vertices_obj(600_000)
    t0 = time.perf_counter()
    with pytest.raises(MeshError, match=r"v.obj: 600,003 vertices, over the 524,286"):
        load_mandrel(obj, "v.obj", cell)
    assert time.perf_counter() - t0 < 1.0
    stl = b"\0" * 80 + struct.pack("<I", 200_000) + b"\0" * (50 * 200_000)
    with pytest.raises(MeshError, match=r"b.stl: 200,000 triangles exceed the limit of 174,762"):
        load_mandrel(stl, "b.stl", cell)


def test_an_obj_with_two_coordinate_vertices_names_the_line(cell: Cell) -> None:
    """Vertices of two coordinates (an IndexError escaped the loader) are one MeshError with the
    line of the first such vertex."""
    with pytest.raises(MeshError) as e:
        load_mandrel(b"v 0 0 0\nv 100 0\n" + bad_files.two_coordinate_obj(), "xy.obj", cell)
    assert str(e.value) == (
        "xy.obj, line 2: 'v 100 0' has 2 coordinate(s): a vertex needs three coordinates (x y z); "
        "fix the file"
    )


def test_a_tilted_sheet_is_not_a_mandrel_and_a_tilted_part_is(cell: Cell) -> None:
    """A single triangle tilted against every axis, and a box 0.5 mm thick turned 30 deg about
    two axes, are refused as flat (they passed the axis-aligned check); the same box 20 mm
    thick loads."""
    with pytest.raises(MeshError, match=r"tri.obj: the mesh is flat: [0-9.e-]+ mm thick across"):
        load_mandrel(bad_files.slanted_triangle_obj(), "tri.obj", cell)
    turn = trimesh.transformations.euler_matrix(np.radians(30), np.radians(30), 0.0)
    thin = trimesh.creation.box(extents=(80.0, 60.0, 0.5)).apply_transform(turn)
    assert thin.extents.min() > 1.0  # every axis-aligned extent is over 1 mm
    with pytest.raises(MeshError, match=r"thin.stl: the mesh is flat: 0.5 mm thick across"):
        load_mandrel(_export(thin, "stl"), "thin.stl", cell)
    thick = trimesh.creation.box(extents=(80.0, 60.0, 20.0)).apply_transform(turn)
    assert load_mandrel(_export(thick, "stl"), "thick.stl", cell).warnings == []


def test_a_part_with_too_little_area_is_refused(cell: Cell) -> None:
    """A 12 x 1.2 x 1.2 mm needle (over the size and thickness floors, 0.6 cm^2 of surface)
    is refused by its area."""
    needle = trimesh.creation.box(extents=(12.0, 1.2, 1.2))
    with pytest.raises(MeshError, match=r"n.stl: the surface has 0.605 cm\^2 of area, under the 1"):
        load_mandrel(_export(needle, "stl"), "n.stl", cell)


@pytest.mark.parametrize("target", ["/dev/zero", "fifo"])
def test_a_mesh_path_to_a_device_or_fifo_is_refused_unread(
    cell: Cell, tmp_path: Path, target: str
) -> None:
    """part.stl linking to /dev/zero (it grew to 2.7 GB and a MemoryError) or a FIFO (it hung)
    is one MeshError, at once."""
    p = tmp_path / "part.stl"
    if target == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to(target)
    t0 = time.perf_counter()
    kind = "a FIFO" if target == "fifo" else "a device"
    with pytest.raises(MeshError, match=rf"part.stl is {kind}, not a regular file; give a file"):
        load_mandrel_file(p, cell)
    assert time.perf_counter() - t0 < 1.0


def test_a_vertex_farther_than_any_drawing_is_refused(cell: Cell) -> None:
    """A box with one corner moved to 1e300 mm (found by the fuzz tests: trimesh's corner merge
    overflowed, with warnings, before the size check) is refused by its distance."""
    box = _box_mm()
    box.vertices[0] = [1e300, 0.0, 0.0]
    with pytest.raises(MeshError, match=r"far.obj: a vertex lies 1e\+297 m from the file's origin"):
        load_mandrel(_export(box, "obj"), "far.obj", cell)
