"""twin/control/registry.py: a method registered at run time is in the registry, its gain in
``Gains``, the presets, the gains files and the delay check, with the verdict its law's recursion
gives; unregistered, everything is as before; a bad entry is refused."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

import pytest

from tests.control.toy_method import K_TOY, TOY
from twin.control.delay_stability import FilterAxis, delay_stability
from twin.control.gains import GAIN_PRESETS, Gains, GainSpec, gain_names, preset_name
from twin.control.gains_file import gains_from_text
from twin.control.method import MethodInfo
from twin.control.pblf import PBPT_GAINS
from twin.control.registry import (
    METHOD_KEYS,
    METHODS,
    MethodError,
    method_info,
    method_keys,
    register_method,
    registered_method,
    unregister_method,
)
from twin.model.errors import RangeError, ScenarioError
from twin.model.ranges import NumberRange
from twin.model.timing import TIMING_PROFILES
from twin.run.build import build_loop, prepare_scenario
from twin.run.scenario import Scenario
from twin.study.spec import scenario_key

_AXIS = ((1.0, FilterAxis(1e-4, 0.5)),)
_AXES = ((_AXIS, _AXIS),) * 6
"""Six control axes, each seen by one filter axis of the leader's and one of the head's."""
ONE_SAMPLE_LATE = TIMING_PROFILES["ideal"].with_changes(transport_ms=30)
"""Ideal drives behind a transport delay of one control interval: a command moves its joints
during the next interval, all of it (tau = 0)."""


@pytest.fixture
def toy() -> Iterator[MethodInfo]:
    """The toy method, registered for one test."""
    with registered_method(TOY) as info:
        yield info


def _state() -> dict[str, Any]:
    """Everything the registry and the gains show."""
    return {
        "keys": method_keys(),
        "methods": list(METHODS),
        "gain_names": gain_names(),
        "fields": [f.name for f in dataclasses.fields(Gains)],
        "presets": {k: g.as_dict() for k, g in GAIN_PRESETS.items()},
        "default": Gains().as_dict(),
        "repr": repr(Gains()),
        "key": scenario_key(Scenario()),
        "class_has_toy": hasattr(Gains, K_TOY.name),
    }


def _toy_radius(k: float) -> float:
    """Spectral radius of the toy follower's recursion one sample late, derived by hand.

    With tau = 0 the arm moves by the command of the sample before: y(k+1) = y(k) + u(k-1), and
    u = -k y, so y(k+1) - y(k) + k y(k-1) = 0 and z^2 - z + k = 0. For k <= 1/4 the roots are
    real, the larger (1 + sqrt(1 - 4k)) / 2; beyond, a complex pair of modulus sqrt(k), so the
    loop is stable for 0 < k < 1 and unstable from k = 1 on.
    """
    return (1.0 + math.sqrt(1.0 - 4.0 * k)) / 2.0 if k <= 0.25 else math.sqrt(k)


def test_a_registered_method_is_in_the_registry_and_its_gain_in_gains(toy: MethodInfo) -> None:
    """The toy's key comes last in the registry's keys, its gain last among Gains' fields, with
    its help, range and each preset's value; METHOD_KEYS keeps the built-ins it was taken with."""
    assert method_keys() == (*METHOD_KEYS, "toy") and method_info("toy") is toy
    assert toy.gains == ("k_p1", "k_p2", "k_toy")
    assert gain_names()[-1] == "k_toy" and dataclasses.fields(Gains)[-1].name == "k_toy"
    assert Gains.help("k_toy") == K_TOY.help
    assert Gains().k_toy == 0.5 and Gains(k_toy=1.2).k_toy == 1.2
    with pytest.raises(RangeError, match=r"k_toy must be in \[0, 1.5\], got 1.6"):
        Gains(k_toy=1.6)
    assert GAIN_PRESETS["sim"].k_toy == 0.5 and GAIN_PRESETS["exp"].k_toy == 0.6
    assert dataclasses.asdict(GAIN_PRESETS["exp"])["k_toy"] == 0.6


def test_a_scenario_preset_made_before_the_registration_has_the_gain(toy: MethodInfo) -> None:
    """paper-exp's gains (taken at import) hold the toy gain's exp value and still name their
    preset; an edited gain set made before the registration reads the gain's default."""
    g = Scenario.from_preset("paper-exp").gains
    assert g.k_toy == 0.6 and preset_name(g) == "exp"
    assert preset_name(dataclasses.replace(g, k_toy=0.7)) is None


def test_a_gains_file_may_set_the_gain_and_name_the_method(toy: MethodInfo) -> None:
    """A gains file for the toy sets its gain, checked against the gain's own range."""
    loaded = gains_from_text('{"method": "toy", "base": "exp", "gains": {"k_toy": 1.2}}', "f")
    assert loaded.gains.k_toy == 1.2 and loaded.gains.k_p1 == GAIN_PRESETS["exp"].k_p1
    with pytest.raises(ScenarioError, match=r"field gains.k_toy: 1.8 is not in \[0, 1.5\]"):
        gains_from_text('{"gains": {"k_toy": 1.8}}', "f")


@pytest.mark.parametrize("k", [0.1, 0.5, 0.9, 0.99, 1.01, 1.2])
@pytest.mark.parametrize("preset", ["sim", "exp"])
def test_the_delay_check_gives_the_toy_law_its_own_recursion(
    toy: MethodInfo, k: float, preset: str
) -> None:
    """One sample late, the toy's loop has the radius of z^2 - z + k (the leader's PD and the
    filters stay below it): stable below k = 1, unstable beyond with no latency margin."""
    g = dataclasses.replace(GAIN_PRESETS[preset], k_toy=k)
    r = delay_stability("toy", g, ONE_SAMPLE_LATE, _AXES)
    assert r.spectral_radius == pytest.approx(_toy_radius(k), rel=1e-9)
    assert r.stable == (k < 1.0)
    if k > 1.0:
        assert r.latency_margin_ms == 0


def test_the_toy_runs_in_the_closed_loop_reading_only_its_gains(toy: MethodInfo) -> None:
    """Built by the loop's builder and stepped 40 samples, the toy reads exactly the gains its
    entry lists (the leader's and its own)."""
    read: set[str] = set()
    names = frozenset(gain_names())

    class Reading(Gains):
        def __getattribute__(self, name: str) -> Any:
            if name in names:
                read.add(name)
            return super().__getattribute__(name)

    sc = Scenario(methods=("toy",), duration_s=0.5)
    prep = prepare_scenario(dataclasses.replace(sc, gains=Reading(**Gains().as_dict())))
    loop = build_loop(prep, "toy")
    try:
        for _ in range(40):
            loop.step()
    finally:
        loop.close()
    assert read == set(toy.gains)


def test_unregistering_leaves_everything_as_before() -> None:
    """Registered then unregistered, the toy leaves the keys, the gains, their fields, presets
    and default, and the default scenario's study key as they were; its key and gain are then
    unknown again."""
    before = _state()
    with registered_method(TOY):
        assert _state() != before
    assert _state() == before
    with pytest.raises(ScenarioError, match="unknown method 'toy'"):
        delay_stability("toy", Gains(), ONE_SAMPLE_LATE, _AXES)
    with pytest.raises(ScenarioError, match="unknown gain"):
        gains_from_text('{"gains": {"k_toy": 0.4}}', "f")
    with pytest.raises(TypeError, match="k_toy"):
        Gains(k_toy=0.4)


def test_an_unknown_method_in_the_delay_check_is_an_error() -> None:
    """delay_stability refuses a key no method is registered under, naming the registered ones
    (it never falls back to another method's law)."""
    with pytest.raises(ScenarioError, match=r"unknown method 'nope'; choose from pblf, pblf_ff"):
        delay_stability("nope", Gains(), TIMING_PROFILES["cell"], _AXES)


def _with(**changes: Any) -> MethodInfo:
    return dataclasses.replace(TOY, **changes)


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        (_with(key="pblf"), "the key is taken by PBLF"),
        (_with(key="My toy"), "a key is lower case letters"),
        (_with(color="purple"), "is not #rrggbb"),
        (_with(loop=TOY.build), "loop must be its LoopModel"),
        (
            _with(gain_specs=(dataclasses.replace(PBPT_GAINS[0], presets={"sim": 1, "exp": 1}),)),
            "gain 'k_s1' is declared already, differently",
        ),
        (_with(gain_specs=(dataclasses.replace(K_TOY, presets={"sim": 0.5}),)), "each preset"),
        (_with(gain_specs=(dataclasses.replace(K_TOY, name="as_dict"),)), "Gains' own attrib"),
        (
            _with(
                gain_specs=(GainSpec("k_toy", "", {"sim": 1.0, "exp": 0.9}, NumberRange(0, 0.5)),)
            ),
            "gain 'k_toy''s sim value: k_toy must be in",
        ),
    ],
)
def test_a_bad_entry_is_refused_and_changes_nothing(entry: MethodInfo, message: str) -> None:
    """Each faulty entry raises MethodError with the fault named, and the registry and the
    gains stay as they were."""
    before = _state()
    with pytest.raises(MethodError, match=message):
        register_method(entry)
    assert _state() == before


def test_a_method_can_be_taken_away_and_back() -> None:
    """Unregistering a built-in keeps the gains other methods read, drops those it alone read,
    and registering it again restores them (at the end of the order)."""
    sots = unregister_method("sots")
    try:
        assert "sots" not in method_keys()
        assert "sots_w_f" not in gain_names() and "k_s3" in gain_names()
    finally:
        register_method(sots)
    assert method_keys() == METHOD_KEYS and gain_names()[-2:] == ("sots_w_f", "sots_w_l")
