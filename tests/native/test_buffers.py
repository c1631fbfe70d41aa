"""twin/_buffers.h: every array argument of every compiled function is checked for its element
type, shape, contiguity and (where written) writability, and a wrong one is a TypeError naming
the function, the argument, what it needs and what it got, never other numbers read from it."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pytest

from twin.native import KERNELS, kernel


class Call(NamedTuple):
    """A valid call of one compiled function, and which of its arguments are arrays."""

    module: str
    function: str
    args: list[Any]
    arrays: dict[int, tuple[str, bool]]
    """Argument index -> (its name in the errors, whether the function writes into it)."""


def _f(*shape: int) -> np.ndarray:
    return np.zeros(shape)


def _i(*shape: int) -> np.ndarray:
    return np.zeros(shape, np.int64)


def _b(*shape: int) -> np.ndarray:
    return np.zeros(shape, bool)


def _calls() -> list[Call]:
    """One valid call of each compiled function, with small arrays of the shapes it needs."""
    from planner.surface import Surface, _Grid
    from twin.kinematics.rss import _packed_geometry
    from twin.kinematics.serial import _packed
    from twin.model.cell import nominal_cell
    from twin.plant.sight import box_planes

    cell = nominal_cell()
    geometry = _packed_geometry(cell.leader)
    T_home = np.eye(4)
    T_home[2, 3] = cell.leader.home_height_m
    joints, tip = _packed(cell.arm, cell.head)
    planes, sphere = box_planes(np.zeros(3), np.ones(3))
    pieces = np.array([[0.0, 0.0, 6.0, 1.0, *sphere]])
    frames = np.eye(4)[:3].reshape(1, 12).copy()
    drive = [np.full(13, v) for v in (0.1, 0.0, 0.5, 1.0, 1.0, -1.0, 1.0, 0.0)]
    box = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    surface = Surface(type("Mesh", (), {"vertices": box, "faces": np.array([[0, 1, 2]])})())
    grid = _Grid.of(surface._lo, surface._hi)
    nf = len(surface._box)
    n, n_p = 4, 2
    ones = np.ones(n, np.uint8)
    return [
        Call("twin.plant._drives", "drive_step", [*drive, 0.01, _b(13), _b(13)],
             {0: ("target", False), 1: ("drive", True), 2: ("gain", False), 3: ("cap", False),
              4: ("vmax", False), 5: ("lo", False), 6: ("hi", False), 7: ("q", True),
              9: ("speed", True), 10: ("pos", True)}),
        Call("twin.kinematics._rss", "fk",
             [geometry, _f(6), np.ascontiguousarray(T_home[:3]), 1e-9, 50, _f(4, 4)],
             {0: ("geometry", False), 1: ("q", False), 2: ("guess", False), 5: ("out", True)}),
        Call("twin.kinematics._rss", "ik",
             [geometry, np.array([0, 0, cell.leader.home_height_m, 0, 0, 0.0]), 1.0, 0.01,
              -3.0, 3.0, True, _f(6)],
             {0: ("geometry", False), 1: ("pose", False), 7: ("q", True)}),
        Call("twin.kinematics._rss", "rods",
             [geometry, _f(6), np.ascontiguousarray(T_home[:3]), _f(6, 7)],
             {0: ("geometry", False), 1: ("q", False), 2: ("T", False), 3: ("out", True)}),
        Call("twin.kinematics._serial", "fk_jacobian", [joints, tip, _f(6), _f(4, 4), _f(6, 6)],
             {0: ("joints", False), 1: ("head", False), 2: ("q", False), 3: ("T", True),
              4: ("J", True)}),
        Call("twin.kinematics._serial", "links", [joints, _f(6), np.eye(4)[:3].copy(), _f(6, 12)],
             {0: ("joints", False), 1: ("q", False), 2: ("base", False), 3: ("out", True)}),
        Call("twin.kinematics._serial", "ik",
             [joints, tip, np.eye(4)[:3].copy(), _f(6), 1e-9, 1e-9, 3, _f(6, 6)],
             {0: ("joints", False), 1: ("head", False), 2: ("target", False), 3: ("q", True),
              7: ("J", True)}),
        Call("twin.sensing._measure", "geometry",
             [_f(62), _f(n, 6), _f(2, 12), n, n_p, _f(n, 3), _f(2, n, 2), _b(n), _f(2 * n, 3),
              _f(2 * n, 3)],
             {0: ("params", False), 1: ("objects", False), 2: ("poses", False), 5: ("pts", True),
              6: ("uv", True), 7: ("ok", True), 8: ("ray_from", True), 9: ("ray_to", True)}),
        Call("twin.sensing._measure", "select",
             [ones, n, n_p, n, _b(n), _f(2, n, 2), True, _f(2, n, 2), _f(n, 3), _f(2, n, 2),
              _f(n, 3)],
             {0: ("ok", True), 4: ("blocked", False), 5: ("uv_all", False), 7: ("noise", False),
              8: ("model_all", False), 9: ("uv", True), 10: ("model", True)}),
        Call("twin.sensing._measure", "triangulate",
             [_f(42), _f(2, n, 2), _f(n, 3), n, n_p, _f(n, 3), _f(2, 15)],
             {0: ("cams", False), 1: ("uv", False), 2: ("model", False), 5: ("tri", True),
              6: ("moments", True)}),
        Call("twin.sensing._measure", "fit", [_f(2, 15), 0, _f(n, 3), _f(n, 3), 0, n, _f(4, 4)],
             {0: ("moments", False), 2: ("model", False), 3: ("tri", False), 6: ("T", True)}),
        Call("twin.plant._sight", "classify",
             [planes, pieces, frames, _f(2, 3), np.full((2, 3), 2.0), 2, 0.003, _b(2), _i(2),
              _f(2, 3), _f(2, 3)],
             {0: ("planes", False), 1: ("pieces", False), 2: ("frames", False), 3: ("a", False),
              4: ("b", False), 7: ("blocked", True), 8: ("undecided", True), 9: ("ua", True),
              10: ("ub", True)}),
        Call("twin.plant._sight", "turned", [np.tile(frames, (2, 1)), _f(2), 0, 2, _f(2, 12)],
             {0: ("origins", False), 1: ("q", False), 4: ("out", True)}),
        Call("twin.plant._sight", "posed", [np.tile([0, 0, 0, 0, 0, 0, 1.0], (2, 1)), 2, _f(2, 12)],
             {0: ("pq", False), 2: ("out", True)}),
        Call("planner._surface", "closest",
             [np.full((2, 3), 0.2), 2, nf, surface._tri, surface._box, surface.face_normals,
              grid.origin_h, grid.dims, grid.start, len(grid.start) - 1, grid.faces,
              len(grid.faces), 1e-12, np.full(nf, -1, np.int64), _f(2, 3), _f(2), _i(2)],
             {0: ("points", False), 3: ("tri", False), 4: ("box", False), 5: ("normals", False),
              6: ("grid", False), 7: ("dims", False), 8: ("start", False),
              10: ("cell_faces", False), 13: ("stamp", True), 14: ("out_points", True),
              15: ("out_distance", True), 16: ("out_face", True)}),
    ]  # fmt: skip


def _other_type(a: np.ndarray) -> np.ndarray:
    """The same shape in a type the argument does not take (int64 for float64, else float64)."""
    return a.astype(np.int64 if a.dtype == np.float64 else np.float64)


def _strided(a: np.ndarray) -> np.ndarray:
    """The same shape and type, every other element of a larger array: not C-contiguous."""
    wide = np.zeros((*a.shape[:-1], 2 * a.shape[-1]), a.dtype)
    wide[..., ::2] = a
    return wide[..., ::2]


def _narrower(a: np.ndarray) -> np.ndarray:
    """One element fewer along the last axis (a wrong shape, and too few for a capacity)."""
    return np.ascontiguousarray(a[..., :-1])


def _read_only(a: np.ndarray) -> np.ndarray:
    out = a.copy()
    out.flags.writeable = False
    return out


WRONG: dict[str, Callable[[np.ndarray], Any]] = {
    "other type": _other_type,
    "float32": lambda a: a.astype(np.float32),
    "not contiguous": _strided,
    "wrong shape": _narrower,
    "a list": lambda a: a.tolist(),
}
"""Each way of being wrong."""


def _described(value: Any) -> str:
    """What the error says it got, as twin/_buffers.h words it."""
    if not isinstance(value, np.ndarray):
        return f"{type(value).__name__}, which is not an array"
    contiguous = "" if value.flags.c_contiguous else ", not C-contiguous"
    return f"{value.dtype} of shape {value.shape}{contiguous}"


CALLS = _calls()


def test_every_compiled_function_is_covered() -> None:
    """Each function of each built module has its valid call here, and that call runs."""
    for k in KERNELS:
        if kernel(k.name).compiled is None:
            continue
        module = importlib.import_module(k.module)
        names = {n for n in dir(module) if callable(getattr(module, n)) and not n.startswith("_")}
        assert names == {c.function for c in CALLS if c.module == k.module}, k.module
    for c in CALLS:
        fn = getattr(importlib.import_module(c.module), c.function)
        fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in c.args])


@pytest.mark.skipif(
    any(kernel(k.name).compiled is None for k in KERNELS), reason="a compiled module is not built"
)
@pytest.mark.parametrize("wrong", sorted(WRONG))
@pytest.mark.parametrize("call", CALLS, ids=[f"{c.module}.{c.function}" for c in CALLS])
def test_a_wrong_array_is_a_type_error_naming_it(call: Call, wrong: str) -> None:
    """Each array argument in turn given another type, float32, a strided view, one element
    fewer along its last axis or a list: TypeError naming the function, the argument, what it
    needs and what it got; no array of the call is written."""
    fn = getattr(importlib.import_module(call.module), call.function)
    for i, (name, written) in call.arrays.items():
        args = [a.copy() if isinstance(a, np.ndarray) else a for a in call.args]
        args[i] = WRONG[wrong](args[i])
        kept = {j: a.copy() for j, a in enumerate(args) if isinstance(a, np.ndarray)}
        need = "writable " if written else ""
        with pytest.raises(TypeError) as e:
            fn(*args)
        message = str(e.value)
        assert message.startswith(f"{call.function}: {name} needs a C-contiguous {need}"), message
        assert message.endswith(f"; got {_described(args[i])}"), message
        for j, a in kept.items():
            np.testing.assert_array_equal(args[j], a)


@pytest.mark.skipif(
    any(kernel(k.name).compiled is None for k in KERNELS), reason="a compiled module is not built"
)
@pytest.mark.parametrize("call", CALLS, ids=[f"{c.module}.{c.function}" for c in CALLS])
def test_a_read_only_output_is_refused(call: Call) -> None:
    """An array the function writes into, given read-only: TypeError naming it."""
    fn = getattr(importlib.import_module(call.module), call.function)
    for i, (name, written) in call.arrays.items():
        if not written:
            continue
        args = list(call.args)
        args[i] = _read_only(args[i])
        with pytest.raises(TypeError, match=rf"^{call.function}: {name} needs .*, read-only$"):
            fn(*args)


@pytest.mark.skipif(kernel("drives").compiled is None, reason="the compiled step was not built")
def test_an_int64_target_to_drive_step_is_refused_not_read_as_tiny_doubles() -> None:
    """The case that was read as 5e-324 rad/s: an int64 array of the right byte length."""
    from twin.plant import _drives

    args = [np.full(13, v) for v in (0.1, 0.0, 0.5, 1.0, 1.0, -1.0, 1.0, 0.0)]
    args[0] = np.ones(13, np.int64)
    with pytest.raises(TypeError) as e:
        _drives.drive_step(*args, 0.01, np.zeros(13, bool), np.zeros(13, bool))
    assert str(e.value) == (
        "drive_step: target needs a C-contiguous float64 array of shape (13,); "
        "got int64 of shape (13,)"
    )
