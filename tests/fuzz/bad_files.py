"""The bad files of issue 35 and the valid files the fuzz tests mutate, built in code.

Each builder returns the file's bytes; nothing is written to disk here. The GLB builders lay
out glTF 2.0 by hand (a 12-byte header, a JSON chunk and a binary chunk), so a test can give a
file any node graph or accessor it likes, which no exporter would write.
"""

from __future__ import annotations

import io
import json
import struct
from typing import Any

import numpy as np

CSV_HEADER = "t_s,x_mm,y_mm,z_mm,gamma_deg,beta_deg,alpha_deg\n"


def course_csv() -> bytes:
    """A valid course: 60 mm along the D-prism's flat face at 20 mm/s (the guide's example)."""
    rows = [
        "0.0,-30.20,-46.37,255.0,24.09,0.0,-90.0",
        "1.0,-11.95,-38.21,255.0,24.09,0.0,-90.0",
        "2.0,6.31,-30.04,255.0,24.09,0.0,-90.0",
        "3.0,24.56,-21.88,255.0,24.09,0.0,-90.0",
    ]
    return ("# head tip in F_ref\n" + CSV_HEADER + "\n".join(rows) + "\n").encode()


def course_json() -> bytes:
    """The same course as JSON."""
    doc = {
        "units": {"length": "mm", "angle": "deg"},
        "t_s": [0.0, 1.0, 2.0, 3.0],
        "pose": [
            [-30.20, -46.37, 255.0, 24.09, 0.0, -90.0],
            [-11.95, -38.21, 255.0, 24.09, 0.0, -90.0],
            [6.31, -30.04, 255.0, 24.09, 0.0, -90.0],
            [24.56, -21.88, 255.0, 24.09, 0.0, -90.0],
        ],
    }
    return json.dumps(doc).encode()


def huge_time_csv() -> bytes:
    """A course whose second sample is at t = 1e308 s (an OverflowError before the fix)."""
    return (CSV_HEADER + "0,60,0,255,0,0,0\n1e308,61,0,255,0,0,0\n").encode()


def box_mesh(kind: str) -> bytes:
    """A valid 80 x 60 x 200 mm box in mm as an STL, OBJ, PLY or GLB file."""
    import trimesh

    box = trimesh.creation.box(extents=(80.0, 60.0, 200.0))
    if kind == "glb":
        return bytes(trimesh.Scene(box).export(file_type="glb"))
    out = box.export(file_type=kind)
    return out if isinstance(out, bytes) else out.encode()


def two_coordinate_obj() -> bytes:
    """An OBJ whose vertices have two coordinates (an IndexError before the fix)."""
    return b"v 0 0\nv 100 0\nv 0 100\nf 1 2 3\n"


def slanted_triangle_obj() -> bytes:
    """One triangle, tilted against every axis (it passed as a mandrel before the fix)."""
    return b"v 0 0 0\nv 100 0 0\nv 0 100 50\nf 1 2 3\n"


def many_vertices_obj(vertices: int = 2_000_000) -> bytes:
    """A slanted triangle and ``vertices`` more vertices no face uses (16 MB at 2 M)."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 100.0, (vertices, 3))
    body = "".join(f"v {x:.2f} {y:.2f} {z:.2f}\n" for x, y, z in pts)
    return slanted_triangle_obj() + body.encode()


def glb(doc: dict[str, Any], binary: bytes = b"") -> bytes:
    """A GLB of this JSON layout and binary chunk (each padded to 4 bytes)."""
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if binary:
        chunks += struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def _grid(triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """A bumpy sheet of at least ``triangles`` triangles: float32 positions, uint32 indices."""
    cols = 50
    rows = -(-triangles // (2 * cols))
    i, j = np.meshgrid(np.arange(rows + 1), np.arange(cols + 1), indexing="ij")
    pos = np.stack([i * 2.0, j * 2.0, np.sin(i) * np.cos(j) * 5.0], axis=-1).reshape(-1, 3)
    k = (i[:-1, :-1] * (cols + 1) + j[:-1, :-1]).ravel()
    quads = np.stack([k, k + 1, k + cols + 1, k + 1, k + cols + 2, k + cols + 1], axis=-1)
    faces = quads.reshape(-1, 3)[:triangles]
    return pos.astype(np.float32), faces.astype(np.uint32)


def mesh_glb(triangles: int, nodes: list[dict[str, Any]], roots: list[int] | None = None) -> bytes:
    """A GLB of one mesh of ``triangles`` triangles and these nodes (the scene's roots: every
    node, unless given)."""
    pos, faces = _grid(triangles)
    pos_bytes, idx_bytes = pos.tobytes(), faces.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes))) if roots is None else roots}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(pos),
                "type": "VEC3",
                "min": pos.min(axis=0).tolist(),
                "max": pos.max(axis=0).tolist(),
            },
            {"bufferView": 1, "componentType": 5125, "count": faces.size, "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos_bytes)},
            {"buffer": 0, "byteOffset": len(pos_bytes), "byteLength": len(idx_bytes)},
        ],
        "buffers": [{"byteLength": len(pos_bytes) + len(idx_bytes)}],
    }
    return glb(doc, pos_bytes + idx_bytes)


def instancing_bomb(triangles: int = 10_000, instances: int = 1_000) -> bytes:
    """One mesh of 10,000 triangles placed by 1,000 nodes: 0.24 MiB on disk, 10 M triangles
    once placed."""
    nodes = [{"mesh": 0, "translation": [0.001 * n, 0.0, 0.0]} for n in range(instances)]
    return mesh_glb(triangles, nodes)


def cycle_glb() -> bytes:
    """A GLB whose nodes 0 and 1 are each other's child (trimesh looped to its iteration
    limit, a ValueError, before the fix)."""
    return mesh_glb(12, [{"mesh": 0, "children": [1]}, {"children": [0]}], roots=[0])


def png_bomb(side: int = 12_000) -> bytes:
    """A PNG of side x side pixels at one bit each: about 140 kB, 144 M pixels decoded."""
    from PIL import Image

    out = io.BytesIO()
    Image.new("1", (side, side)).save(out, format="PNG")
    return out.getvalue()


def textured_box_glb(png: bytes) -> bytes:
    """The 80 x 60 x 200 mm box as a GLB whose one material's texture is ``png``."""
    import trimesh

    box = trimesh.creation.box(extents=(80.0, 60.0, 200.0))
    pos = np.asarray(box.vertices, np.float32)
    idx = np.asarray(box.faces, np.uint32)
    uv = np.zeros((len(pos), 2), np.float32)
    parts = [pos.tobytes(), idx.tobytes(), uv.tobytes(), png]
    offsets = np.cumsum([0] + [len(p) for p in parts]).tolist()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "TEXCOORD_0": 2}, "indices": 1, "material": 0}
                ]
            }
        ],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"bufferView": 3, "mimeType": "image/png"}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(pos),
                "type": "VEC3",
                "min": pos.min(axis=0).tolist(),
                "max": pos.max(axis=0).tolist(),
            },
            {"bufferView": 1, "componentType": 5125, "count": idx.size, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": len(uv), "type": "VEC2"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": offsets[k], "byteLength": len(parts[k])} for k in range(4)
        ],
        "buffers": [{"byteLength": offsets[-1]}],
    }
    return glb(doc, b"".join(parts))


def ascii_box(kind: str) -> bytes:
    """The box as an ASCII STL or ASCII PLY (the exporters write binary by default)."""
    import trimesh

    box = trimesh.creation.box(extents=(80.0, 60.0, 200.0))
    if kind == "stl":
        return trimesh.exchange.stl.export_stl_ascii(box).encode()
    return bytes(trimesh.exchange.ply.export_ply(box, encoding="ascii"))


def results_folder_files() -> dict[str, bytes]:
    """A valid results folder's study.json and results.csv (two points, one method, made-up
    numbers), as a study writes them."""
    from twin.study.runs import METRIC_COLUMNS

    doc = {
        "schema": 1,
        "study_file": "study.toml",
        "study_text": '[grid]\nlatency_ms = [0, 30]\n[base]\nmethods = ["pblf"]\n',
        "points": 2,
        "runs": 2,
        "finished": 2,
        "failed": 0,
        "swept": ["latency_ms"],
        "seeds": [0],
        "plots": [],
        "computed_on": {"this machine": 2},
        "engine": "test",
        "wall_s": 1.5,
    }
    head = ["point", "latency_ms", "method", "seed", *METRIC_COLUMNS, "sim_s", "wall_s", "status"]
    rows = [
        [
            str(p),
            str(lat),
            "pblf",
            "0",
            *(f"{0.1 * (k + 1):.3f}" for k in range(24)),
            "7",
            "0.5",
            "ok",
        ]
        for p, lat in ((0, 0), (1, 30))
    ]
    csv = "\n".join(",".join(r) for r in [head, *rows]) + "\n"
    return {"study.json": json.dumps(doc, indent=1).encode(), "results.csv": csv.encode()}
