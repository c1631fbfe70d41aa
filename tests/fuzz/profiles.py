"""How long the fuzz tests search: a brief profile for ``make test``, a long one by command.

``HYPOTHESIS_PROFILE=long .venv/bin/python -m pytest tests/fuzz`` runs each property with 2,000
examples (about three minutes on two cores); without it each runs ``BRIEF`` examples, so the
fuzz tests together stay under a minute (25 s here, docs/benchmarks.md). The profiles are registered under names of their own
and applied by decorator (``@FUZZ``), so loading them changes no other test's settings.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

__all__ = ["FUZZ", "PROFILE", "BRIEF", "LONG"]

BRIEF = 60
"""Examples per property in make test."""
LONG = 2_000
"""Examples per property in the long run."""

_COMMON = {
    "deadline": None,  # a loaded machine's timings say nothing about the loaders
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}
settings.register_profile("afp-fuzz-brief", max_examples=BRIEF, **_COMMON)  # type: ignore[arg-type]
settings.register_profile("afp-fuzz-long", max_examples=LONG, **_COMMON)  # type: ignore[arg-type]

PROFILE = {"long": "afp-fuzz-long", "brief": "afp-fuzz-brief", "": "afp-fuzz-brief"}.get(
    os.environ.get("HYPOTHESIS_PROFILE", ""), "afp-fuzz-brief"
)
"""The profile in use: ``long`` when HYPOTHESIS_PROFILE says so, brief otherwise."""

FUZZ = settings(settings.get_profile(PROFILE))
"""The decorator that gives a fuzz test its profile."""
