"""Shared fixtures: the nominal cell and plants that are always closed."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from planner.mandrels import builtin_mandrel
from twin.model.cell import Cell, nominal_cell
from twin.plant.plant import Plant


@pytest.fixture(scope="session")
def cell() -> Cell:
    """The nominal cell."""
    return nominal_cell()


@pytest.fixture
def plant(cell: Cell) -> Iterator[Plant]:
    """A plant of the nominal cell with the D-prism mounted."""
    p = Plant(cell, builtin_mandrel("d_prism", cell).mesh)
    yield p
    p.close()
