"""Controller gains: per-sample, dimensionless, declared by the methods that read them (design.md §9).

A command u is the joint displacement wanted over the next sample; the servo gets u / dt. Every
gain is a scalar times the 6 x 6 identity, as in the paper's Sec. 4. No gain is written here: the
module that reads a gain declares it (``GainSpec``: its name, its help with the equation, its range
and its value in each preset), and the registry adds it to ``Gains`` when a method that reads it is
registered (the leader's PD gains come with every method). ``Gains`` is then one frozen record of
every registered method's gains, with the dataclass fields the faces read: the web page's gain
fields, the gains files, the study key and the checks all see a new method's gains.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import FrozenInstanceError, dataclass, field, fields, make_dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from twin.model.errors import ScenarioError, shown
from twin.model.ranges import NumberRange

__all__ = [
    "Gains",
    "GainSpec",
    "GAIN_RANGE",
    "GAIN_PRESETS",
    "PRESET_NAMES",
    "gains_preset",
    "preset_name",
    "gain_names",
    "gain_spec",
    "declare_gains",
    "withdraw_gains",
]

GAIN_RANGE = NumberRange(0.0, 2.0)
"""Accepted range of every gain [-]: beyond 2 per sample every law here is far past unstable."""
PRESET_NAMES = ("sim", "exp")
"""The gain presets, the paper's Sec. 4: simulation and experiment. Every gain has a value in
each; the first is also what a gain set leaves out takes."""


@dataclass(frozen=True)
class GainSpec:
    """One gain as the module that reads it declares it."""

    name: str
    """Its name: a field of ``Gains``, a key of the gains files (``k_s1``)."""
    help: str
    """What it does, with its equation (help texts and tooltips)."""
    presets: Mapping[str, float] = field(hash=False)
    """Its value in each preset of ``PRESET_NAMES``."""
    range: NumberRange = GAIN_RANGE
    """Its accepted values."""

    @property
    def default(self) -> float:
        """The value a gain set that does not give it takes: the first preset's."""
        return self.presets[PRESET_NAMES[0]]


_SPECS: dict[str, GainSpec] = {}
"""The declared gains, in declaration order (the order of ``Gains``' fields)."""


class Gains:
    """The gains of every registered method [-] (per sample); ``Gains.help`` says what each does.

    Built from keywords, each checked against its range; a gain left out takes its ``sim`` preset
    value. Frozen, compared and hashed by value, and a dataclass to ``dataclasses.fields``,
    ``asdict`` and ``replace`` (its field table is rebuilt from the declarations). An instance
    made before a gain was declared reads that gain's default, except the presets themselves,
    which take their own value of it.
    """

    __dataclass_fields__: ClassVar[dict[str, Any]] = {}

    if TYPE_CHECKING:  # the gains are declared at run time; each one reads as a float

        def __getattr__(self, name: str) -> float: ...

    def __init__(self, **values: float) -> None:
        unknown = [k for k in values if k not in _SPECS]
        if unknown:
            raise TypeError(f"Gains() got an unexpected keyword argument {unknown[0]!r}")
        for name, spec in _SPECS.items():
            value = values.get(name, spec.default)
            spec.range.check(name, value)
            object.__setattr__(self, name, value)

    def _values(self) -> tuple[float, ...]:
        own = self.__dict__
        return tuple(own.get(n, s.default) for n, s in _SPECS.items())

    def __setattr__(self, name: str, value: object) -> None:
        raise FrozenInstanceError(f"cannot assign to field {name!r}")

    def __delattr__(self, name: str) -> None:
        raise FrozenInstanceError(f"cannot delete field {name!r}")

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        assert isinstance(other, Gains)
        return self._values() == other._values()

    def __hash__(self) -> int:
        return hash(self._values())

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={v!r}" for n, v in zip(_SPECS, self._values(), strict=True))
        return f"{type(self).__qualname__}({body})"

    @staticmethod
    def help(name: str) -> str:
        """What a gain does, with its equation (for help texts and tooltips)."""
        return gain_spec(name).help

    def as_dict(self) -> dict[str, float]:
        """Every gain by name."""
        return {n: float(v) for n, v in zip(_SPECS, self._values(), strict=True)}


GAIN_PRESETS: dict[str, Gains] = {name: Gains() for name in PRESET_NAMES}
"""The paper's Sec. 4: the simulation and the experiment gains. The same objects for the whole
process: declaring a gain gives each its preset value in place."""


def declare_gains(specs: Iterable[GainSpec]) -> None:
    """Make each gain not yet declared a field of ``Gains`` (after the others), with its preset
    values; a name declared already is left as it is (the registry refuses a different spec of
    it). The registry calls this when it registers a method."""
    new = [s for s in specs if s.name not in _SPECS]
    for s in new:
        _SPECS[s.name] = s
        setattr(Gains, s.name, s.default)  # what an instance made before it was declared reads
        for preset, g in GAIN_PRESETS.items():
            object.__setattr__(g, s.name, s.presets[preset])
    if new:
        _rebuild_fields()


def withdraw_gains(names: Iterable[str]) -> None:
    """Remove these gains from ``Gains`` and its presets (the registry calls this when no
    registered method reads them any more)."""
    gone = [n for n in names if n in _SPECS]
    for n in gone:
        del _SPECS[n]
        delattr(Gains, n)
        for g in GAIN_PRESETS.values():
            g.__dict__.pop(n, None)
    if gone:
        _rebuild_fields()


def _rebuild_fields() -> None:
    """``Gains``' dataclass field table from the declarations, made by the dataclasses module
    itself (each field's metadata: its range and help)."""
    table = make_dataclass(
        "Gains",
        [
            (s.name, "float", field(default=s.default, metadata={"range": s.range, "help": s.help}))
            for s in _SPECS.values()
        ],
        frozen=True,
    )
    Gains.__dataclass_fields__ = {f.name: f for f in fields(table)}


def gain_spec(name: str) -> GainSpec:
    """The declaration of a gain; ``ScenarioError`` naming the gains otherwise."""
    try:
        return _SPECS[name]
    except KeyError:
        raise ScenarioError(
            "gains", f"unknown gain {shown(name)}; the gains are {' '.join(_SPECS)}"
        ) from None


def gain_names() -> tuple[str, ...]:
    """Field names of ``Gains``, in order."""
    return tuple(_SPECS)


def gains_preset(name: str) -> Gains:
    """A preset by name ('sim' or 'exp'); ``ScenarioError`` otherwise."""
    if name not in GAIN_PRESETS:
        raise ScenarioError(
            "gains", f"unknown gain preset {shown(name)}; choose one of {', '.join(GAIN_PRESETS)}"
        )
    return GAIN_PRESETS[name]


def preset_name(gains: Gains) -> str | None:
    """The name of the preset these gains equal, or None for edited gains."""
    return next((n for n, g in GAIN_PRESETS.items() if g == gains), None)
