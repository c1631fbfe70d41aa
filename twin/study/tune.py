"""Gain tuning: Optuna asks for gains, the study engine's Dask workers try them (design.md §16).

A tuning file is a study file (``[base]``, an optional ``[grid]``, ``seeds``) with a ``[tune]``
table::

    [tune]
    method = "pblf"                 # the method whose gains are tuned
    objective = "rmse_position"     # or rmse_orientation, max_position, placement
    trials = 40
    seed = 0                        # the sampler's seed (default 0)
    batch = 4                       # trials asked at a time and run in parallel (default 4)

    [tune.space]                    # gains (Gains fields) and their [low, high]
    k_s1 = [0.05, 1.0]
    k_s2 = [0.0, 0.5]
    lam = [0.01, 0.5]

A trial's objective is averaged over every grid point and seed (robust tuning across errors or
courses). Safety first: a trial whose gains the linear check of §9 calls unstable at the
scenario's timing, or whose latency margin is below the scenario's latency plus one control
interval, is rejected before anything is simulated (Optuna is told it was pruned, with the
spectral radius as its value, so the sampler moves towards stable gains). Trials are
asked ``batch`` at a time and told in trial order, so the sequence of trials depends on the file
only, not on the number of workers. The Optuna storage lives in DIR (``optuna.db``) and the
sampler's state after the last told batch beside it (``sampler.json``): running the same command
again goes on from where it stopped and asks the trials an uninterrupted tuning would have asked.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from twin.control.gains import GAIN_RANGE, Gains, gain_names
from twin.control.gains_file import GAINS_KIND
from twin.control.registry import METHOD_KEYS, METHODS
from twin.model.control_interval import CONTROL_DT
from twin.model.errors import TwinError
from twin.model.ranges import finite_number
from twin.run.error_figure import PNG_OPTIONS
from twin.run.loop_stability import method_stability
from twin.run.machine import machine_counts
from twin.study.sampler_state import sampler_for, save_sampler
from twin.study.spec import (
    FileSpot,
    RunTask,
    StudyError,
    StudySpec,
    read_text,
    scenario_key,
    study_from_text,
    study_tasks,
)
from twin.study.store import ResultStore

__all__ = [
    "TuneSpec",
    "OBJECTIVES",
    "load_tune",
    "tune_from_text",
    "run_tune",
    "TuneOutcome",
    "TuneError",
    "trial_verdict",
]


def _mean(row: dict[str, Any], cols: list[str]) -> float:
    return float(np.mean([float(row[c]) for c in cols]))


OBJECTIVES: dict[str, tuple[str, str, Callable[[dict[str, Any]], float]]] = {
    "rmse_position": (
        "course RMSE of position, mean of x, y, z [mm]",
        "minimize",
        lambda r: _mean(r, [f"rmse_{a}_mm" for a in "xyz"]),
    ),
    "rmse_orientation": (
        "course RMSE of orientation, mean of gamma, beta, alpha [deg]",
        "minimize",
        lambda r: _mean(r, [f"rmse_{a}_deg" for a in ("gamma", "beta", "alpha")]),
    ),
    "max_position": (
        "largest course position error of x, y, z [mm]",
        "minimize",
        lambda r: max(float(r[f"max_{a}_mm"]) for a in "xyz"),
    ),
    "placement": (
        "share of the course within every placement tolerance [%]",
        "maximize",
        lambda r: float(r["placement_pct"]),
    ),
}
"""objective -> (what it is, direction, its value from a results row)."""

_TRIALS_MAX = 10_000
_BATCH_MAX = 64


@dataclass(frozen=True)
class TuneSpec:
    """A parsed tuning file."""

    study: StudySpec
    """Its [base], [grid] and seeds (methods: the tuned one)."""
    method: str
    """The method tuned."""
    objective: str
    """An ``OBJECTIVES`` key."""
    trials: int
    """Trials in all (rejected ones and those whose runs failed included)."""
    space: dict[str, tuple[float, float]]
    """Gain -> [low, high]."""
    seed: int
    """The sampler's seed."""
    batch: int
    """Trials asked at a time."""


def load_tune(path: str | Path) -> TuneSpec:
    """Read and check a tuning file (``StudyError`` for anything wrong with it)."""
    return tune_from_text(read_text(path), Path(path))


def tune_from_text(text: str, path: Path) -> TuneSpec:
    """A tuning from its text."""
    import tomllib

    w = FileSpot(path, text, StudyError)
    spec = study_from_text(text, path, frozenset({"tune"}))
    doc = tomllib.loads(text)
    if spec.random_n:
        w.fail(None, "random", "a tuning averages over [grid] points; [random] is for studies")
    t = doc.get("tune")
    if not isinstance(t, dict):
        w.fail(
            None, None, "a tuning file needs a [tune] table with method, trials and [tune.space]"
        )
    for k in t:
        if k not in ("method", "objective", "trials", "seed", "batch", "space"):
            w.fail(
                "tune",
                k,
                "unknown key; [tune] has method, objective, trials, seed, batch and [tune.space]",
            )
    method = t.get("method")
    if not isinstance(method, str) or method not in METHOD_KEYS:
        w.fail("tune", "method", f"method must be one of {', '.join(METHOD_KEYS)}, got {method!r}")
    if "methods" in spec.base:
        w.fail("base", "methods", "a tuning runs its [tune] method only: leave methods out")
    objective = t.get("objective", "rmse_position")
    if not isinstance(objective, str) or objective not in OBJECTIVES:
        w.fail(
            "tune",
            "objective",
            f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}",
        )
    trials = t.get("trials")
    if not isinstance(trials, int) or isinstance(trials, bool) or not 1 <= trials <= _TRIALS_MAX:
        w.fail("tune", "trials", f"trials must be a whole number in [1, {_TRIALS_MAX}]")
    seed = t.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        w.fail("tune", "seed", "the sampler's seed must be a whole number in [0, 4294967295]")
    batch = t.get("batch", 4)
    if not isinstance(batch, int) or isinstance(batch, bool) or not 1 <= batch <= _BATCH_MAX:
        w.fail("tune", "batch", f"batch must be a whole number in [1, {_BATCH_MAX}]")
    space_doc = t.get("space")
    if not isinstance(space_doc, dict) or not space_doc:
        w.fail(
            None,
            "tune",
            "add [tune.space] with a gain and its [low, high], e.g. k_s1 = [0.05, 1.0]",
        )
    names = gain_names()
    space: dict[str, tuple[float, float]] = {}
    for k, v in space_doc.items():
        if k not in names:
            w.fail("tune.space", k, f"unknown gain; the gains are {' '.join(names)}")
        used = METHODS[method].gains
        if k not in used:
            w.fail(
                "tune.space",
                k,
                f"{METHODS[method].label} does not use {k} (every trial would give the same "
                f"value); it uses {' '.join(used)}",
            )
        if (
            not isinstance(v, list)
            or len(v) != 2
            or not all(finite_number(x) for x in v)
            or not v[0] < v[1]
        ):
            w.fail("tune.space", k, "a gain maps to [low, high], two numbers, low < high")
        if not (GAIN_RANGE.contains(float(v[0])) and GAIN_RANGE.contains(float(v[1]))):
            w.fail("tune.space", k, f"[low, high] must lie {GAIN_RANGE.text()}, the gains' range")
        space[k] = (float(v[0]), float(v[1]))
    base = dict(spec.base) | {"methods": [method]}
    study = replace(spec, base=base)
    _, tasks = study_tasks(study)  # every point checked now, before anything runs
    if objective == "placement" and any(t.scenario.mandrel == "none" for t in tasks):
        w.fail(
            "tune",
            "objective",
            "the placement objective measures the tow laid on the mandrel, and a point has "
            'mandrel = "none": choose a mandrel or another objective',
        )
    return TuneSpec(study, method, objective, trials, space, seed, batch)


def trial_verdict(spec: TuneSpec, tasks: list[RunTask], gains: Gains) -> tuple[bool, str, Any]:
    """Whether the gains may be simulated: stable, and a latency margin of at least the
    scenario's latency plus one control interval at every point. (ok, reason, worst check)."""
    seen: dict[tuple[Any, ...], Any] = {}
    worst = None
    for t in tasks:
        sc = t.scenario
        key = (sc.timing, sc.noise_scale, sc.assumed_latency_ms)
        if key in seen:
            continue
        r = method_stability(spec.method, gains, sc.timing, sc.noise_scale, sc.assumed_latency_ms)
        seen[key] = r
        need = sc.timing.latency_ms + round(CONTROL_DT * 1e3)
        if not r.stable or r.at_edge:
            return False, f"unstable (spectral radius {r.spectral_radius:.4f})", r
        if r.latency_margin_ms is not None and r.latency_margin_ms < need:
            return False, f"latency margin {r.latency_margin_ms} ms < {need} ms", r
        if worst is None or (r.latency_margin_ms or 10**6) < (worst.latency_margin_ms or 10**6):
            worst = r
    return True, "", worst


@dataclass(frozen=True)
class TuneOutcome:
    """What a tuning call did."""

    trials: int
    """Trials finished (complete, rejected or failed) in all."""
    new_trials: int
    """Trials run by this call."""
    best_value: float | None
    """The best objective value so far."""
    best_gains: Gains | None
    """Its gains."""
    wall_s: float
    """Wall time of the call [s]."""
    interrupted: bool
    """Whether Ctrl-C stopped it."""
    note: str = ""
    """Something the user should know about this call ('' when nothing), e.g. that the sampler's
    saved state could not be used."""


_N_STARTUP = 8
"""Random trials before TPE models the history."""


@contextlib.contextmanager
def _ctrl_c_deferred() -> Iterator[None]:
    """Ctrl-C inside the block takes effect at its end, so a batch is told and the sampler's state
    saved together or not at all (only in the main thread, where Python handles signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, _frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if hit and old is signal.default_int_handler:
            raise KeyboardInterrupt
        if hit and callable(old):
            old(signal.SIGINT, None)


def _gains_of(spec: TuneSpec, base: Gains, params: dict[str, float]) -> Gains:
    return replace(base, **{k: float(v) for k, v in params.items() if k in spec.space})


def run_tune(
    spec: TuneSpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dashboard: bool = False,
    progress: bool = True,
    on_trial: Callable[[int], None] | None = None,
) -> TuneOutcome:
    """Run the missing trials of the tuning, then write gains.json, trials.csv and the plots."""
    import optuna
    from optuna.trial import TrialState
    from tqdm import tqdm

    from twin.study.engine import close_client, start_client
    from twin.study.runs import run_task

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    _, base_tasks = study_tasks(spec.study)
    base_gains = base_tasks[0].scenario.gains
    store = ResultStore(out / "runs")
    study = _open_study(spec, out)
    left = study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    if left:
        # Left running by an interrupted call: recorded as failed, not counted, asked again.
        cut = list(study.user_attrs.get("interrupted", [])) + [tr.number for tr in left]
        study.set_user_attr("interrupted", cut)
        for tr in left:
            study.tell(tr.number, state=TrialState.FAIL)

    done = len(_counted(study))
    failure = ""
    note = ""
    if done < spec.trials:
        study.sampler, note = sampler_for(spec.seed, _N_STARTUP, out, done)
        if note:
            print(f"note: {note}", file=sys.stderr)
    new, interrupted, client = 0, False, None
    bar = tqdm(
        total=spec.trials,
        initial=min(done, spec.trials),
        unit="trial",
        file=sys.stderr,
        disable=not progress,
    )
    try:
        while done < spec.trials:
            n = min(spec.batch, spec.trials - done)
            drawn = []
            for _ in range(n):
                trial = study.ask()
                params = {k: trial.suggest_float(k, lo, hi) for k, (lo, hi) in spec.space.items()}
                gains = _gains_of(spec, base_gains, params)
                tasks = []
                for t in base_tasks:
                    sc = replace(t.scenario, gains=gains)
                    tasks.append(replace(t, scenario=sc, key=scenario_key(sc)))
                drawn.append((trial, gains, tasks))
            # The verdicts (PBLF-FF's margin search takes about a second) run on the workers
            # side by side, unless every run is stored already (a finished tuning run again).
            if any(not store.has(t.key) for _, _, tasks in drawn for t in tasks):
                if client is None:
                    client, _engine = start_client(workers, scheduler, dashboard)
                verdicts = client.gather(
                    [
                        client.submit(trial_verdict, spec, base_tasks, g, pure=False)
                        for _, g, _ in drawn
                    ]
                )
            else:
                verdicts = [trial_verdict(spec, base_tasks, g) for _, g, _ in drawn]
            asked = []
            for (trial, _gains, tasks), (ok, reason, check) in zip(drawn, verdicts, strict=True):
                trial.set_user_attr("reason", reason)
                if check is not None:
                    trial.set_user_attr("spectral_radius", float(check.spectral_radius))
                    trial.set_user_attr("latency_margin_ms", check.latency_margin_ms)
                asked.append((trial, tasks if ok else []))
            futures: dict[str, Any] = {}
            for _trial, tasks in asked:
                for t in tasks:
                    if t.key not in futures and not store.has(t.key):
                        if client is None:
                            client, _engine = start_client(workers, scheduler, dashboard)
                        futures[t.key] = client.submit(run_task, t, key=f"run-{t.key}", pure=False)
            if futures:
                assert client is not None
                for key, row in zip(futures, client.gather(list(futures.values())), strict=True):
                    store.put(key, row)
            with _ctrl_c_deferred():
                for trial, tasks in asked:  # told in trial order: the same sequence on any cluster
                    _tell(study, trial, tasks, store, spec.objective)
                done = len(_counted(study))
                save_sampler(study.sampler, spec.seed, done, out)
            failure = _all_runs_failed(study, spec)
            for trial, _tasks in asked:
                new += 1
                bar.update(1)
                if on_trial is not None:
                    on_trial(trial.number)
            if failure:
                break
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        if client is not None:
            close_client(client)
    best = _write_outputs(spec, study, base_gains, base_tasks, out)
    if failure:
        raise TuneError(f"{failure}; see {out / 'trials.csv'}")
    return TuneOutcome(
        done,
        new,
        None if best is None else best[0],
        None if best is None else best[1],
        time.perf_counter() - t0,
        interrupted,
        note,
    )


class TuneError(TwinError):
    """A tuning cannot go on: its storage is unreadable or another tuning's, or its runs fail."""


_IDENTITY = "tuning"
"""The study attribute that records which tuning a storage holds."""


def _identity(spec: TuneSpec) -> dict[str, Any]:
    """What makes a storage's trials this tuning's: everything in the file but the number of
    trials and the batch (raising ``trials`` goes on with the same trials), as written."""
    return {
        "method": spec.method,
        "objective": spec.objective,
        "space": {k: list(v) for k, v in spec.space.items()},
        "seed": spec.seed,
        "points": {"base": spec.study.base, "grid": spec.study.grid},
        "seeds": list(spec.study.seeds),
    }


def _open_study(spec: TuneSpec, out: Path) -> Any:
    """The Optuna study in DIR/optuna.db: new, or this tuning's own (another tuning's, or a file
    that is not a storage, is refused by name)."""
    import optuna

    db = out / "optuna.db"
    direction = OBJECTIVES[spec.objective][1]
    try:
        study = optuna.create_study(
            study_name="tune",
            storage=f"sqlite:///{db.resolve()}",
            load_if_exists=True,
            direction="minimize" if direction == "minimize" else "maximize",
        )
        held = study.user_attrs.get(_IDENTITY)
    except Exception as e:  # sqlalchemy and optuna raise many types for a file that is not theirs
        raise TuneError(
            f"{db} cannot be read as a tuning's storage ({type(e).__name__}: "
            f"{str(e).splitlines()[0][:160]}); delete it or give another --out"
        ) from None
    ident = json.loads(json.dumps(_identity(spec)))  # as the storage gives it back
    if held is None:
        study.set_user_attr(_IDENTITY, ident)
    elif held != ident:
        what = [k for k in ident if held.get(k) != ident[k]]
        named = {"points": "[base] or [grid]", "space": "[tune.space]"}
        raise TuneError(
            f"{out} holds the trials of another tuning (its {', '.join(named.get(k, k) for k in what)} "
            f"differ from {spec.study.path}'s); give another --out, or delete {out} to start again"
        )
    return study


def _counted(study: Any) -> list[Any]:
    """The trials that count towards ``trials``: told complete, rejected, or failed by their runs
    (not those an interruption cut short, which are asked again)."""
    from optuna.trial import TrialState

    cut = set(study.user_attrs.get("interrupted", []))
    return [
        tr
        for tr in study.get_trials(deepcopy=False)
        if tr.state in (TrialState.COMPLETE, TrialState.PRUNED)
        or (tr.state == TrialState.FAIL and tr.number not in cut)
    ]


def _all_runs_failed(study: Any, spec: TuneSpec) -> str:
    """'' while the tuning can go on; why not when no trial has completed and the runs of at least
    a batch of trials have failed (a tuning that can only fail stops instead of asking on)."""
    from optuna.trial import TrialState

    counted = _counted(study)
    if any(tr.state == TrialState.COMPLETE for tr in counted):
        return ""
    failed = [tr for tr in counted if tr.state == TrialState.FAIL]
    if len(failed) < min(spec.batch, spec.trials):
        return ""
    reason = failed[0].user_attrs.get("reason", "failed")
    return f"the runs of all {len(failed)} trial(s) so far failed, none completed ({reason})"


def _tell(study: Any, trial: Any, tasks: list[RunTask], store: ResultStore, objective: str) -> None:
    """Tell Optuna one trial's outcome: pruned (rejected before running), failed, or its value."""
    from optuna.trial import TrialState

    if not tasks:
        # TPE ranks pruned trials by their last reported value: report the spectral radius
        # (closer to stable is better), so the sampler is led towards the stable region instead
        # of clustering round rejected gains.
        rho = float(trial.user_attrs.get("spectral_radius", 10.0))
        trial.report(rho if OBJECTIVES[objective][1] == "minimize" else -rho, step=0)
        study.tell(trial, state=TrialState.PRUNED)
        return
    rows = [store.get(t.key) or {"status": "lost"} for t in tasks]
    bad = [r["status"] for r in rows if r.get("status") != "ok"]
    if bad:
        trial.set_user_attr("reason", f"run failed: {bad[0]}"[:300])
        study.tell(trial, state=TrialState.FAIL)
        return
    value = float(np.mean([OBJECTIVES[objective][2](r) for r in rows]))
    if not math.isfinite(value):
        trial.set_user_attr("reason", "objective not finite (a run diverged)")
        study.tell(trial, state=TrialState.FAIL)
        return
    trial.set_user_attr("wall_s", round(sum(float(r["wall_s"]) for r in rows), 3))
    study.tell(trial, value)


def _write_outputs(
    spec: TuneSpec, study: Any, base_gains: Gains, tasks: list[RunTask], out: Path
) -> tuple[float, Gains] | None:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    cols = [
        "trial",
        "state",
        "value",
        *spec.space,
        "reason",
        "spectral_radius",
        "latency_margin_ms",
        "wall_s",
    ]
    with (out / ".trials.csv.tmp").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for tr in trials:
            w.writerow(
                [
                    tr.number,
                    tr.state.name.lower(),
                    "" if tr.value is None else repr(float(tr.value)),
                    *(repr(float(tr.params[k])) if k in tr.params else "" for k in spec.space),
                    tr.user_attrs.get("reason", ""),
                    tr.user_attrs.get("spectral_radius", ""),
                    tr.user_attrs.get("latency_margin_ms", ""),
                    tr.user_attrs.get("wall_s", ""),
                ]
            )
    (out / ".trials.csv.tmp").replace(out / "trials.csv")
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    plots = _plots(spec, study, trials, out)
    if not complete:
        return None
    best = study.best_trial
    gains = _gains_of(spec, base_gains, best.params)
    ok, reason, check = trial_verdict(spec, tasks, gains)
    label, direction, _ = OBJECTIVES[spec.objective]
    # Which machines computed the best trial's runs (as a study's study.json says of its runs).
    store = ResultStore(out / "runs")
    rows = [store.get(scenario_key(replace(t.scenario, gains=gains))) or {} for t in tasks]
    doc = {
        "schema": 1,
        "kind": GAINS_KIND,
        "method": spec.method,
        "gains": gains.as_dict(),
        "objective": {
            "name": spec.objective,
            "what": label,
            "direction": direction,
            "value": float(best.value),
            "trial": best.number,
        },
        "stability": {
            "stable": bool(ok),
            "reason": reason,
            "spectral_radius": None if check is None else float(check.spectral_radius),
            "latency_margin_ms": None if check is None else check.latency_margin_ms,
        },
        "seeds": list(spec.study.seeds),
        "points": len({t.point for t in tasks}),
        "trials": {
            "complete": len(complete),
            "rejected": sum(t.state == TrialState.PRUNED for t in trials),
            "failed": sum(t.state == TrialState.FAIL for t in trials),
        },
        "space": {k: list(v) for k, v in spec.space.items()},
        "tune_file": str(spec.study.path),
        "tune_text": spec.study.text,
        "plots": plots,
        "computed_on": machine_counts(rows),
    }
    (out / "gains.json").write_text(json.dumps(doc, indent=1))
    return float(best.value), gains


def _plots(spec: TuneSpec, study: Any, trials: list[Any], out: Path) -> list[str]:
    from optuna.trial import TrialState

    from twin.study.plots import pyplot

    plt = pyplot()

    label, direction, _ = OBJECTIVES[spec.objective]
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    names = []
    fig, ax = plt.subplots(figsize=(7, 4))
    if done:
        xs = [t.number for t in done]
        ys = [float(t.value) for t in done]
        pick = min if direction == "minimize" else max
        best = [pick(ys[: i + 1]) for i in range(len(ys))]
        ax.plot(xs, ys, "o", ms=4, label="trial")
        ax.step(xs, best, where="post", color="C3", label="best so far")
    rej = [t.number for t in trials if t.state == TrialState.PRUNED]
    if rej:
        ax.plot(rej, [ax.get_ylim()[1]] * len(rej), "x", color="0.5", label="rejected (stability)")
    ax.set_xlabel("trial")
    ax.set_ylabel(label)
    ax.set_title(f"Tuning {spec.method}: {spec.objective}")
    if ax.get_legend_handles_labels()[0]:  # nothing complete or rejected: no legend
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "objective.png", dpi=90, **PNG_OPTIONS)
    plt.close(fig)
    names.append("objective.png")
    if len(done) >= 2 and len(spec.space) >= 1:
        import optuna

        try:
            # PED-ANOVA needs nothing beyond numpy (fANOVA would need scikit-learn).
            imp = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()
            )
        except (ValueError, RuntimeError, ImportError, ZeroDivisionError):
            imp = {}
        if imp:
            fig, ax = plt.subplots(figsize=(6, 0.5 + 0.5 * len(imp)))
            keys = list(imp)[::-1]
            ax.barh(keys, [imp[k] for k in keys])
            ax.set_xlabel("importance for the objective (PED-ANOVA) [-]")
            ax.set_title(f"Which gains matter ({len(done)} trials)")
            fig.tight_layout()
            fig.savefig(out / "importance.png", dpi=90, **PNG_OPTIONS)
            plt.close(fig)
            names.append("importance.png")
    return names
