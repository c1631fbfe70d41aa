"""What a mesh file would cost, counted from its structure before any mesh is built.

trimesh builds everything a file describes before the mandrel loader can count it: a GLB of one
10,000-triangle mesh placed by 1,000 nodes is 0.24 MiB on disk and 10 M triangles (1.2 GB)
once its scene is flattened; an accessor without data is filled with zeros of whatever count
it claims; a header may announce a billion faces. ``mesh_budget_problem`` reads only the parts
of the file that say how much there is (an STL's face count, an OBJ's ``v`` and ``f`` lines, a
PLY's header, a GLB's JSON chunk) and says what is over the budget, or ``''`` when nothing is.
The budget is the mandrel loader's own (``planner.mandrel_io``): faces, instances included, and
vertices as stored in the file (up to three per face before shared corners are merged).

A GLB is checked further, as glTF 2.0 lays it out: the node graph must be a forest (a node
that is its own ancestor is refused, where trimesh would loop until its iteration limit), every
index must point at an existing entry, and the numbers its accessors would fill are counted
over all of them, since trimesh decodes every accessor whether a mesh uses it or not.
"""

from __future__ import annotations

import json
import struct
from typing import Any

from twin.model.errors import shown

__all__ = ["mesh_budget_problem", "GLB_JSON_CAP_BYTES", "GLB_NUMBERS_CAP", "MeshBudget"]

GLB_JSON_CAP_BYTES = 4 * 1024 * 1024
"""Largest JSON chunk of a GLB read [bytes]: a mesh's layout takes a few kilobytes, its data
lives in the binary chunk."""
GLB_NUMBERS_CAP = 8 * 1024 * 1024
"""Most numbers all of a GLB's accessors may hold together (positions, normals, texture
coordinates and indices of a mesh at the face limit take under 6 M)."""

_GLB_MAGIC = 0x46546C67  # b"glTF"
_JSON_CHUNK = 0x4E4F534A  # b"JSON"
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_SATURATE = 10**15  # path counts stop growing here: far over any budget, still a small int


class MeshBudget:
    """The counts a mandrel may have (``planner.mandrel_io`` gives its own)."""

    def __init__(self, max_faces: int, max_file_vertices: int) -> None:
        self.max_faces = max_faces
        """Most triangles, every instance counted."""
        self.max_file_vertices = max_file_vertices
        """Most vertices as the file stores them (before shared corners are merged)."""


def mesh_budget_problem(data: bytes, kind: str, name: str, budget: MeshBudget) -> str:
    """Why the file would cost more than ``budget`` or cannot be laid out as ``kind`` says
    (one line naming ``name``, the place and the fix), or ``''``."""
    if kind == "glb":
        return _glb(data, name, budget)
    if kind == "stl":
        faces = _stl_faces(data)
        return _over(name, faces, 0, budget)
    if kind == "obj":
        vertices = data.count(b"\nv ") + data.count(b"\nv\t") + data.startswith((b"v ", b"v\t"))
        faces = data.count(b"\nf ") + data.count(b"\nf\t") + data.startswith((b"f ", b"f\t"))
        return _over(name, faces, vertices, budget)
    if kind == "ply":
        return _ply(data, name, budget)
    return ""


def _over(name: str, faces: int, vertices: int, budget: MeshBudget, where: str = "") -> str:
    if faces > budget.max_faces:
        return (
            f"{name}{where}: {faces:,} triangles exceed the limit of {budget.max_faces:,} "
            "(counted from the file before loading it); decimate the mesh"
        )
    if vertices > budget.max_file_vertices:
        return (
            f"{name}{where}: {vertices:,} vertices, over the {budget.max_file_vertices:,} that "
            f"{budget.max_faces:,} triangles can use (counted from the file before loading it); "
            "remove the vertices no face uses, or decimate the mesh"
        )
    return ""


def _stl_faces(data: bytes) -> int:
    """Faces of a binary STL (its count, when the size agrees) or of an ASCII one (facets)."""
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * n == len(data):
            return n
    return data.lower().count(b"endfacet")


def _ply(data: bytes, name: str, budget: MeshBudget) -> str:
    end = data.find(b"end_header", 0, 1 << 20)
    if end < 0:
        return ""  # not a PLY header trimesh could read either: it says so itself
    for i, raw in enumerate(data[:end].splitlines(), start=1):
        words = raw.split()
        if len(words) != 3 or words[0] != b"element":
            continue
        try:
            count = int(words[2])
        except ValueError:
            return f"{name}, line {i}: element {words[1][:20]!r} has no count; fix the header"
        where = f", line {i} (element {words[1][:20].decode('ascii', 'replace')})"
        if count < 0:
            return f"{name}{where}: a negative count; fix the header"
        if words[1] == b"face":
            problem = _over(name, count, 0, budget, where)
        else:
            problem = _over(name, 0, count, budget, where)
        if problem:
            return problem
    return ""


class _Glb:
    """One GLB's JSON chunk, read with every index and count checked."""

    def __init__(self, doc: dict[str, Any], name: str) -> None:
        self.doc, self.name = doc, name

    def fail(self, field: str, message: str) -> ValueError:
        return ValueError(f"{self.name}, glTF field {field}: {message}; fix or re-export the file")

    def entries(self, key: str) -> list[dict[str, Any]]:
        value = self.doc.get(key, [])
        if not isinstance(value, list) or not all(isinstance(e, dict) for e in value):
            raise self.fail(key, "not a list of objects")
        return value

    def count(self, value: Any, field: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise self.fail(field, f"{shown(value)} is not a count")
        return value

    def index(self, value: Any, field: str, into: str, size: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < size:
            raise self.fail(field, f"{shown(value)} is not an index into {into} ({size})")
        return value


def _glb(data: bytes, name: str, budget: MeshBudget) -> str:
    if len(data) < 20:
        return f"{name}: {len(data)} bytes, too short to be a GLB (it starts with a 20-byte header)"
    magic, version, _length, chunk_length, chunk_type = struct.unpack_from("<5I", data)
    if magic != _GLB_MAGIC:
        return f"{name}: not a GLB (it does not start with 'glTF'); export the mesh as binary glTF"
    if version != 2:
        return f"{name}: glTF version {version}; only version 2 is read: export it as glTF 2.0"
    if chunk_type != _JSON_CHUNK:
        return f"{name}: the first chunk is not the JSON layout a GLB starts with; re-export it"
    if chunk_length > GLB_JSON_CAP_BYTES:
        return (
            f"{name}: a JSON layout of {chunk_length:,} bytes, over the {GLB_JSON_CAP_BYTES:,} "
            "a mesh needs; export the geometry alone (no embedded scenes or extras)"
        )
    if 20 + chunk_length > len(data):
        return f"{name}: the JSON chunk runs past the end of the file (truncated?); re-export it"
    try:
        doc = json.loads(data[20 : 20 + chunk_length].decode("utf-8"))
    except UnicodeDecodeError:
        return f"{name}: the JSON layout is not UTF-8 text; re-export the file"
    except RecursionError:
        return f"{name}: the JSON layout is nested too deeply to be a mesh's; re-export the file"
    except ValueError as e:  # JSONDecodeError, and an integer too long to convert
        return f"{name}: the JSON layout is not valid JSON ({str(e)[:80]}); re-export the file"
    if not isinstance(doc, dict):
        return f"{name}: the JSON layout is not an object; re-export the file"
    try:
        return _glb_counts(_Glb(doc, name), budget)
    except ValueError as e:
        return str(e)


def _glb_counts(g: _Glb, budget: MeshBudget) -> str:
    accessors = g.entries("accessors")
    numbers = 0
    for i, a in enumerate(accessors):
        n = g.count(a.get("count"), f"accessors[{i}].count")
        kind = a.get("type", "SCALAR")
        if not isinstance(kind, str) or kind not in _COMPONENTS:
            raise g.fail(f"accessors[{i}].type", f"{shown(kind, 20)} is not an accessor type")
        numbers += n * _COMPONENTS[kind]
        sparse = a.get("sparse")
        if isinstance(sparse, dict):
            numbers += 2 * g.count(sparse.get("count"), f"accessors[{i}].sparse.count")
    if numbers > GLB_NUMBERS_CAP:
        return (
            f"{g.name}: its accessors hold {numbers:,} numbers, over the {GLB_NUMBERS_CAP:,} a "
            "mandrel at the face limit needs (counted from the file before loading it); "
            "decimate the mesh or export the geometry alone"
        )
    mesh_faces: list[int] = []
    mesh_vertices: list[int] = []
    for m, mesh in enumerate(g.entries("meshes")):
        prims = mesh.get("primitives", [])
        if not isinstance(prims, list) or not all(isinstance(p, dict) for p in prims):
            raise g.fail(f"meshes[{m}].primitives", "not a list of objects")
        faces = vertices = 0
        for p, prim in enumerate(prims):
            field = f"meshes[{m}].primitives[{p}]"
            attributes = prim.get("attributes", {})
            if not isinstance(attributes, dict):
                raise g.fail(f"{field}.attributes", "not an object")
            for key, value in attributes.items():
                g.index(value, f"{field}.attributes.{key}", "accessors", len(accessors))
            n_vertices = 0
            if "POSITION" in attributes:
                n_vertices = int(accessors[attributes["POSITION"]].get("count", 0))
            n = n_vertices
            if "indices" in prim:
                k = g.index(prim["indices"], f"{field}.indices", "accessors", len(accessors))
                n = int(accessors[k].get("count", 0))
            mode = prim.get("mode", 4)
            if isinstance(mode, bool) or not isinstance(mode, int) or not 0 <= mode <= 6:
                raise g.fail(f"{field}.mode", f"{shown(mode, 20)} is not a primitive mode (0-6)")
            faces += n // 3 if mode == 4 else max(n - 2, 0) if mode in (5, 6) else 0
            vertices += n_vertices
        mesh_faces.append(faces)
        mesh_vertices.append(vertices)
    nodes = g.entries("nodes")
    children: list[list[int]] = []
    for i, node in enumerate(nodes):
        kids = node.get("children", [])
        if not isinstance(kids, list):
            raise g.fail(f"nodes[{i}].children", "not a list of node indices")
        children.append(
            [
                g.index(c, f"nodes[{i}].children[{j}]", "nodes", len(nodes))
                for j, c in enumerate(kids)
            ]
        )
        if "mesh" in node:
            g.index(node["mesh"], f"nodes[{i}].mesh", "meshes", len(mesh_faces))
    order = _forest_order(g, children)
    paths = [0] * len(nodes)
    for root in _roots(g, children, len(nodes)):
        paths[root] = min(paths[root] + 1, _SATURATE)
    for i in order:  # parents before children
        for c in children[i]:
            paths[c] = min(paths[c] + paths[i], _SATURATE)
    instances = [0] * len(mesh_faces)
    for i, node in enumerate(nodes):
        if "mesh" in node:
            instances[node["mesh"]] = min(instances[node["mesh"]] + paths[i], _SATURATE)
    # trimesh builds every mesh once even when no node places it.
    faces = sum(f * max(k, 1) for f, k in zip(mesh_faces, instances, strict=True))
    vertices = sum(v * max(k, 1) for v, k in zip(mesh_vertices, instances, strict=True))
    if faces > budget.max_faces and max(instances, default=0) > 1:
        return (
            f"{g.name}: {min(faces, _SATURATE):,} triangles once its nodes' instances are "
            f"placed (meshes placed up to {max(instances):,} times), over the limit of "
            f"{budget.max_faces:,}; export the part as one mesh, without instancing, and "
            "decimate it"
        )
    return _over(g.name, faces, vertices, budget)


def _forest_order(g: _Glb, children: list[list[int]]) -> list[int]:
    """The nodes with every parent before its children; ValueError naming a cycle."""
    state = [0] * len(children)  # 0 unseen, 1 on the current path, 2 done
    done: list[int] = []
    for start in range(len(children)):
        if state[start]:
            continue
        stack: list[tuple[int, int]] = [(start, 0)]
        state[start] = 1
        while stack:
            node, k = stack[-1]
            if k < len(children[node]):
                stack[-1] = (node, k + 1)
                child = children[node][k]
                if state[child] == 1:
                    path = [n for n, _ in stack]
                    loop = path[path.index(child) :] + [child]
                    chain = " -> ".join(str(n) for n in loop[:8])
                    raise g.fail(
                        f"nodes[{child}].children",
                        f"the nodes form a cycle ({chain}{' ...' if len(loop) > 8 else ''}): "
                        "a node cannot be its own ancestor",
                    )
                if state[child] == 0:
                    state[child] = 1
                    stack.append((child, 0))
            else:
                state[node] = 2
                done.append(node)
                stack.pop()
    return done[::-1]


def _roots(g: _Glb, children: list[list[int]], n_nodes: int) -> list[int]:
    """The nodes a scene starts from: the default scene's (as trimesh reads it), or every
    node that is no other's child when the file has no scenes."""
    scenes = g.entries("scenes")
    if not scenes:
        child = {c for kids in children for c in kids}
        return [i for i in range(n_nodes) if i not in child]
    which = g.doc.get("scene", 0)
    s = g.index(which, "scene", "scenes", len(scenes))
    roots = scenes[s].get("nodes", [])
    if not isinstance(roots, list):
        raise g.fail(f"scenes[{s}].nodes", "not a list of node indices")
    return [g.index(r, f"scenes[{s}].nodes[{j}]", "nodes", n_nodes) for j, r in enumerate(roots)]
