# Signature of the compiled module planner/_surface.c (see its header for the layout).
from typing import Any

def closest(
    points: Any,
    n: int,
    nf: int,
    tri: Any,
    box: Any,
    normals: Any,
    grid: Any,
    dims: Any,
    start: Any,
    n_cells: int,
    cell_faces: Any,
    n_listed: int,
    tie: float,
    stamp: Any,
    out_points: Any,
    out_distance: Any,
    out_face: Any,
) -> None: ...
