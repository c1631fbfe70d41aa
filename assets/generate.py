"""Regenerate every committed asset from the code: ``python assets/generate.py`` (``make assets``).

Writes the robot descriptions (``assets/robots``: URDF + OBJ, from twin/model/cell.py) and
the built-in mandrels (``assets/mandrels/*.stl``, from planner/mandrels.py): package data,
which a wheel carries and the code finds through the package (importlib.resources).
tests/plant/test_description.py and tests/planner/test_mandrels.py fail when the committed files
differ from what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from planner.mandrels import BUILTIN_MANDRELS, as_trimesh, builtin_mandrel
from twin.model.cell import nominal_cell
from twin.plant.description import write_assets

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "assets"
"""The checkout's assets folder (installed as the package twin.assets), which this writes."""


def main() -> int:
    """Write all assets into assets/ and list them."""
    cell = nominal_cell()
    written = write_assets(cell, OUT / "robots")
    (OUT / "mandrels").mkdir(exist_ok=True)
    for name in BUILTIN_MANDRELS:
        path = OUT / "mandrels" / f"{name}.stl"
        as_trimesh(builtin_mandrel(name, cell).mesh).export(path)
        written.append(path)
    for p in written:
        print(p.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
