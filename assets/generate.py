"""Regenerate every committed asset from the code: ``python assets/generate.py`` (``make assets``).

Writes the robot descriptions (``assets/robots``: URDF + OBJ, from twin/cell.py) and the built-in
mandrels (``assets/mandrels/*.stl``, from planner/mandrels.py). tests/test_description.py and
tests/test_mandrels.py fail when the committed files differ from what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from planner.mandrels import BUILTIN_MANDRELS, as_trimesh, builtin_mandrel
from twin.model.cell import nominal_cell
from twin.plant.description import write_assets

HERE = Path(__file__).resolve().parent


def main() -> int:
    """Write all assets next to this script and list them."""
    cell = nominal_cell()
    written = write_assets(cell, HERE / "robots")
    (HERE / "mandrels").mkdir(exist_ok=True)
    for name in BUILTIN_MANDRELS:
        path = HERE / "mandrels" / f"{name}.stl"
        as_trimesh(builtin_mandrel(name, cell).mesh).export(path)
        written.append(path)
    for p in written:
        print(p.relative_to(HERE.parent))
    return 0


if __name__ == "__main__":
    sys.exit(main())
