"""A tuning's sampler between calls: the TPE sampler's random state saved after each told batch
(``DIR/sampler.json``) and the sampler a call goes on with, so that a tuning stopped and resumed
asks the trials one uninterrupted tuning asks.

The state is JSON numbers, checked field by field when read: a tuning folder may come from
someone else, and a pickle would run its code."""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from twin.files import read_text
from twin.model.errors import TwinError

__all__ = ["SAMPLER_FILE", "sampler_for", "save_sampler"]

SAMPLER_FILE = "sampler.json"
_SAMPLER_SCHEMA = 1


def _generators(sampler: Any) -> dict[str, Any]:
    """The TPE sampler's two random generators (its own and its random start's): all of its
    state that its trials do not give back (the search space it derives from them)."""
    return {"tpe": sampler._rng.rng, "random": sampler._random_sampler._rng.rng}


def _state_doc(rng: np.random.RandomState) -> dict[str, Any]:
    name, keys, pos, has_gauss, gauss = rng.get_state(legacy=True)
    return {"keys": [int(k) for k in keys], "pos": int(pos), "has_gauss": int(has_gauss),
            "gauss": float(gauss), "name": name}  # fmt: skip


def _restored(doc: Any, rng: np.random.RandomState) -> bool:
    """Set ``rng`` to a saved state when the document is one (checked field by field: the folder
    may come from someone else, so it is data, never code); False, untouched, otherwise."""
    if not isinstance(doc, dict) or doc.get("name") != "MT19937":
        return False
    keys, pos, has_gauss, gauss = (doc.get(k) for k in ("keys", "pos", "has_gauss", "gauss"))
    if not (
        isinstance(keys, list)
        and len(keys) == 624
        and all(type(k) is int and 0 <= k < 2**32 for k in keys)
        and type(pos) is int
        and 0 <= pos <= 624
        and has_gauss in (0, 1)
        and isinstance(gauss, float)
        and math.isfinite(gauss)
    ):
        return False
    rng.set_state(("MT19937", np.array(keys, np.uint32), pos, has_gauss, gauss))
    return True


def sampler_for(seed_0: int, n_startup: int, out: Path, told: int) -> tuple[Any, str]:
    """The TPE sampler to ask with (the tuning's seed ``seed_0``; ``n_startup`` random trials
    before TPE models the history), and a note for the user ('' when none).

    A fresh sampler seeded with the tuning's seed when nothing was told yet; else one whose random
    generators are set to the state saved after the last told batch (``_save_sampler``), so that
    a resumed tuning draws what an uninterrupted one would have drawn. A saved state from another
    seed or another number of told trials (a tuning killed while telling, or a folder from before
    the state was saved) is not used: the rest is drawn from the seed again, and the note says the
    sequence differs.
    """
    import optuna

    path = out / SAMPLER_FILE
    saved: Any = None
    with contextlib.suppress(OSError, TwinError, ValueError, RecursionError):
        saved = json.loads(read_text(path, 1 << 20, root=out, name=SAMPLER_FILE))
    if (
        isinstance(saved, dict)
        and saved.get("schema") == _SAMPLER_SCHEMA
        and saved.get("seed") == seed_0
        and saved.get("told") == told
        and isinstance(saved.get("generators"), dict)
    ):
        sampler = optuna.samplers.TPESampler(seed=seed_0, n_startup_trials=n_startup)
        states = saved["generators"]
        if all(_restored(states.get(k), rng) for k, rng in _generators(sampler).items()):
            return sampler, ""
    if told == 0:
        return optuna.samplers.TPESampler(seed=seed_0, n_startup_trials=n_startup), ""
    # Seeded from the seed and the trials told, so the new trials do not repeat the first ones.
    seed = int(np.random.SeedSequence([seed_0, told]).generate_state(1)[0])
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup), (
        f"{out / SAMPLER_FILE} does not hold the sampler's state after the {told} trial(s) "
        "told so far; the new trials are drawn from a seed made of the tuning's seed and that "
        "count, so they differ from what an uninterrupted tuning would have asked"
    )


def save_sampler(sampler: Any, seed: int, told: int, out: Path) -> None:
    """Keep the sampler's random generators after ``told`` trials, atomically, as JSON (a
    pickle would run code from a tuning folder received from someone else)."""
    doc = {
        "schema": _SAMPLER_SCHEMA,
        "seed": seed,
        "told": told,
        "generators": {k: _state_doc(rng) for k, rng in _generators(sampler).items()},
    }
    tmp = out / f".{SAMPLER_FILE}.tmp"
    tmp.write_text(json.dumps(doc))
    tmp.replace(out / SAMPLER_FILE)
