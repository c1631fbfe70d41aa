"""twin/control/registry.py: each method's list of gains is exactly the gains its laws read while
the closed loop runs (so a tuning of any other gain can be refused as doing nothing)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from twin.control.gains import GAIN_PRESETS, Gains, gain_names
from twin.control.registry import METHODS
from twin.run.build import Prepared, build_loop, prepare_scenario
from twin.run.scenario import Scenario

_READ: set[str] = set()
_NAMES = frozenset(gain_names())


class _Reading(Gains):
    """Gains that note every gain field read."""

    def __getattribute__(self, name: str) -> Any:
        if name in _NAMES:
            _READ.add(name)
        return super().__getattribute__(name)


@pytest.fixture(scope="module")
def prep() -> Prepared:
    """A short course, every method."""
    return prepare_scenario(Scenario(methods=tuple(METHODS), duration_s=0.5))


@pytest.mark.parametrize("method", list(METHODS))
def test_the_gains_a_method_lists_are_those_its_loop_reads(prep: Prepared, method: str) -> None:
    """Built and stepped 40 samples with recording gains, the method reads its listed gains and
    no other."""
    rec = _Reading(**dataclasses.asdict(GAIN_PRESETS["sim"]))
    p = prep._replace(scenario=dataclasses.replace(prep.scenario, gains=rec))
    _READ.clear()
    loop = build_loop(p, method)
    try:
        for _ in range(40):
            loop.step()
    finally:
        loop.close()
    assert set(METHODS[method].gains) == _READ
