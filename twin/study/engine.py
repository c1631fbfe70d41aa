"""Run a study on Dask: a local cluster of single-threaded worker processes, or a running one.

``run_study`` expands the study into runs, skips those already stored (resumption), submits the
rest to Dask's distributed scheduler, stores each result the moment it arrives, and then writes
results.csv, study.json and the plots from the store. Ctrl-C keeps everything that finished: the
next call computes only the rest. The numbers do not depend on the engine: a run is a pure
function of its scenario (design.md §15).
"""

from __future__ import annotations

import functools
import gc
import logging
import os
import platform
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twin.model.errors import TwinError, shown_path
from twin.study.results import previous_study, write_results
from twin.study.spec import RunTask, StudySpec, study_tasks
from twin.study.store import ResultStore

if TYPE_CHECKING:
    from twin.study.plots import Figure

__all__ = [
    "StudyOutcome",
    "run_study",
    "WORKERS_MAX",
    "EngineError",
    "start_client",
    "close_client",
]

WORKERS_MAX = 64
"""Worker processes a local cluster may have."""


class EngineError(TwinError):
    """The Dask engine could not be started or reached."""


@dataclass(frozen=True)
class StudyOutcome:
    """What a study call did."""

    runs: int
    """Runs the study has."""
    computed: int
    """Runs computed by this call."""
    reused: int
    """Runs found stored from an earlier call."""
    failed: int
    """Runs whose status is not ``ok``."""
    interrupted: bool
    """Whether Ctrl-C stopped it before every run finished."""
    wall_s: float
    """Wall time of the call [s]: the runs, the outputs written and the cluster closed."""
    sim_s: float
    """Simulated time of the runs computed by this call [s]."""
    engine: str
    """Where the runs ran."""
    note: str = ""
    """Something the user should know ('' when nothing): e.g. that DIR held another study."""


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("afp-twin", "numpy", "scipy", "pybullet", "filterpy", "dask", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


WORKER_PROFILER = "distributed.worker.profile.enabled"
"""Dask's setting for the workers' statistical profiler (off on the local cluster without
``--dashboard``; a remote worker takes it from its environment, design.md §15)."""


WORKER_MALLOC_TRIM = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
"""Dask's setting that makes a nanny start its worker with glibc's ``MALLOC_TRIM_THRESHOLD_`` set.
Setting it at all fixes glibc's mmap threshold at 128 KiB, so every large array of a run is
mapped afresh and faulted in page by page: 13,500 page faults and 8 % more time per run here.
The local cluster leaves it unset (a value in the user's environment still passes through);
a remote nanny takes Dask's setting unless told otherwise (docs/guide/studies.md, design.md §15)."""


SCHEDULER_SATURATION = "distributed.scheduler.worker-saturation"
"""Dask's setting for how many tasks its scheduler hands a worker per thread ahead of time (1.1
by default: a single-threaded worker holds a second run queued behind its running one). The
local cluster takes 1.0, so a study's last two runs go to two workers instead of waiting one
behind the other while the other worker idles (0.6 s of a study's tail, seen here); a remote
scheduler takes it from examples/dask/scheduler.yaml (docs/guide/studies.md, design.md §15)."""


LOCAL_START_ATTEMPTS = 3
"""Tries at starting the local cluster before the study gives up with a message."""

_SCRATCH: dict[int, str] = {}
"""The scratch folder of each local cluster ``start_client`` made, by the cluster's id: the
workers' spill and lock files go there (Dask's default, ``dask-scratch-space`` in the temp
folder, stayed behind after every study), and ``close_client`` removes it."""


def start_client(workers: int | None, scheduler: str | None, dashboard: bool) -> tuple[Any, str]:
    """A Dask client: on the given scheduler, or on a new local cluster."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        failure: EngineError | None = None
        try:
            client = Client(scheduler, timeout=15)
        except ValueError as e:  # distributed's address parser: no port, unknown scheme, ...
            failure = EngineError(
                f"--scheduler {scheduler!r} is not a scheduler address ({e}); give it as "
                "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786, as `dask scheduler` prints it"
            )
        except (OSError, TimeoutError) as e:
            failure = EngineError(
                f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({e}); start one "
                "with `dask scheduler` and its workers with `dask worker ADDRESS`"
            )
        if failure is not None:
            # Raised outside the except clause, so that nothing keeps the half-built Client
            # (its traceback's frames), and collected now: its __del__ closes it on the shared
            # loop, and run later by a collection inside the next Client's start it waited on
            # the lock that start held, forever (a test process hung so).
            gc.collect()
            raise failure
        n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        return client, f"Dask scheduler {scheduler} ({n} worker(s) at the start)"
    n = workers or os.cpu_count() or 1
    if not 1 <= n <= WORKERS_MAX:
        raise EngineError(f"--workers must be in [1, {WORKERS_MAX}], got {n}")
    import dask

    # The workers' statistical profiler samples the running task's stack every 10 ms: it cost
    # a run 19 % of its time here (the same runs in a worker with and without it, and in the
    # client's process). It feeds only the dashboard's profile page, so it runs only with it.
    # None: distributed leaves the variable out of the worker's environment.
    scratch = tempfile.mkdtemp(prefix="afp-twin-dask-")
    settings = {
        WORKER_PROFILER: dashboard,
        WORKER_MALLOC_TRIM: None,
        SCHEDULER_SATURATION: 1.0,
        # The scheduler's and nannies' own lock files too, not only the workers' folders.
        "temporary-directory": scratch,
    }
    with dask.config.set(settings):
        cluster = None
        why = ""
        for attempt in range(LOCAL_START_ATTEMPTS):
            if attempt:
                gc.collect()  # the failed try's half-built cluster, as for a Client above
            try:
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address="127.0.0.1:8787" if dashboard else None,
                    host="127.0.0.1",
                    silence_logs=logging.ERROR,
                    local_directory=scratch,
                )
                break
            except (AssertionError, TimeoutError) as e:
                # distributed gives its IO loop thread 10 s to start and then fails an assert;
                # a loaded machine can miss that once.
                why = f"{type(e).__name__}: {e}"
        if cluster is None:
            shutil.rmtree(scratch, ignore_errors=True)
            raise EngineError(
                f"the local Dask cluster did not start ({why}; tried "
                f"{LOCAL_START_ATTEMPTS} times): the machine may be overloaded; run the "
                "same command again (finished runs are kept), or give --workers 1"
            )
    _SCRATCH[id(cluster)] = scratch
    client = Client(cluster)
    if dashboard:
        print(f"Dask dashboard at {client.dashboard_link}", file=sys.stderr, flush=True)
    return client, f"local Dask cluster, {n} single-threaded worker process(es)"


def close_client(client: Any) -> None:
    """Close a client, and the local cluster if ``start_client`` made one (its scratch folder
    removed)."""
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()
        scratch = _SCRATCH.pop(id(cluster), None)
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


def _plot_count(spec: StudySpec) -> int:
    """How many plots the study draws when a run finishes: one per swept option, one map per
    pair of grid options."""
    n = len(spec.grid)
    return len(spec.swept) + n * (n - 1) // 2


class _PlotWarmer:
    """Readies workers for the plots while the study's last runs finish: once fewer runs are
    left than there are workers, each worker that finishes a run (and so has nothing left to
    do) imports matplotlib and draws a throwaway figure, up to one worker per plot."""

    def __init__(self, client: Any, plots: int) -> None:
        self._client = client
        self._plots = plots
        self._workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        self.warmed: set[str] = set()
        """The workers asked to warm up (by address)."""
        self._futures: list[Any] = []  # held: Dask forgets a task whose futures are all gone

    def finished(self, fut: Any, left: int) -> None:
        """A run's future has finished with ``left`` runs still to come."""
        if left >= self._workers or left == 0 or len(self.warmed) >= self._plots:
            return
        from twin.study.plots import warm

        try:
            where = {w for ws in self._client.who_has([fut]).values() for w in ws}
        except Exception:  # noqa: BLE001 (an optimisation only: the plots are drawn regardless)
            return
        for w in where - self.warmed:
            self.warmed.add(w)
            self._futures.append(self._client.submit(warm, workers=[w], pure=False))


PLOT_WARM_UP_COST = 0.45
"""matplotlib's import and first figure on a worker that has drawn nothing yet, in units of
one metrics figure's drawing (about 0.5 against 1.1 s here)."""


def _plot_cost(figure: Figure) -> float:
    """A figure's drawing time in units of a metrics figure's (a map takes about a third)."""
    return 1.0 if len(figure.options) == 1 else 0.33


def plot_workers(todo: Sequence[Figure], workers: Sequence[str], warmed: set[str]) -> list[str]:
    """The worker to draw each figure on: the dearest figures first, each to the worker that
    would finish its share soonest (a worker not yet warmed starts behind by its warm-up)."""
    load = {w: 0.0 if w in warmed else PLOT_WARM_UP_COST for w in sorted(workers)}
    where = [""] * len(todo)
    for i in sorted(range(len(todo)), key=lambda i: -_plot_cost(todo[i])):
        w = min(load, key=lambda w: load[w])  # the first of equals: the same choice every time
        where[i] = w
        load[w] += _plot_cost(todo[i])
    return where


def draw_on_cluster(
    client: Any, todo: Sequence[Figure], warmed: set[str] | None = None
) -> list[bytes]:
    """The figures' PNGs, drawn side by side on the cluster's workers (here, one after another,
    where the cluster cannot: a worker without matplotlib, or one that died). warmed: the
    workers that have matplotlib loaded already (``_PlotWarmer``)."""
    from twin.study.plots import draw

    try:
        workers = list(client.scheduler_info(n_workers=-1).get("workers", {}))
    except Exception:  # noqa: BLE001 (the placement is an optimisation: Dask's own otherwise)
        workers = []
    where = plot_workers(todo, workers, warmed or set()) if workers else [""] * len(todo)
    # Dask's own keys (unique per call): another study's plot of the same name, on the same
    # scheduler, is another task. The placement is a wish (allow_other_workers): a figure whose
    # worker has gone is drawn by another.
    futures = [
        client.submit(draw, f, pure=False, workers=[w], allow_other_workers=True)
        if w
        else client.submit(draw, f, pure=False)
        for f, w in zip(todo, where, strict=True)
    ]
    try:
        return list(client.gather(futures))
    except Exception:  # noqa: BLE001 (the plots are drawn here instead)
        return [draw(f) for f in todo]


def log_path(out: Path, task: RunTask) -> Path:
    """Where a recorded study writes a run's cell log (``record = true``)."""
    return out / "logs" / f"point{task.point}_{task.method}_seed{task.seed}.mcap"


def run_study(
    spec: StudySpec,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dashboard: bool = False,
    progress: bool = True,
    on_result: Callable[[RunTask, dict[str, Any]], None] | None = None,
) -> StudyOutcome:
    """Run what is missing of the study, then write its results into ``out``."""
    from tqdm import tqdm

    from twin.study.runs import run_task

    t0 = time.perf_counter()
    points, tasks = study_tasks(spec)
    store = ResultStore(out / "runs")
    todo: dict[str, RunTask] = {}
    for t in tasks:
        missing_log = spec.record and not log_path(out, t).exists()
        if t.key not in todo and (not store.has(t.key) or missing_log):
            todo[t.key] = t
    reused = len({t.key for t in tasks}) - len(todo)
    computed, sim_s, interrupted, engine = 0, 0.0, False, "nothing to compute"
    client = None
    warmed: set[str] = set()  # the workers readied for the plots
    try:
        if todo:
            client, engine = start_client(workers, scheduler, dashboard)
            bar = tqdm(total=len(todo), unit="run", file=sys.stderr, disable=not progress)
            from distributed import as_completed

            futures = {}
            tail = _PlotWarmer(client, _plot_count(spec))
            warmed = tail.warmed
            try:
                # Tasks of one course next to each other: a warm worker replans nothing.
                for key, task in todo.items():
                    log = str(log_path(out, task)) if spec.record else None
                    futures[client.submit(run_task, task, log, key=f"run-{key}", pure=False)] = task
                for fut in as_completed(futures):
                    task = futures[fut]
                    try:
                        row = fut.result()
                    except Exception as e:  # noqa: BLE001 (a worker died: record it, go on)
                        row = {"status": f"worker failure: {type(e).__name__}: {e}"}
                    store.put(task.key, row)
                    computed += 1
                    sim_s += float(row.get("sim_s") or 0.0)
                    bar.update(1)
                    tail.finished(fut, len(futures) - computed)
                    if on_result is not None:
                        on_result(task, row)
            except KeyboardInterrupt:
                interrupted = True
                client.cancel(list(futures))
            finally:
                bar.close()
            if interrupted:
                close_client(client)
                client = None
        previous = previous_study(out)
        note = ""
        if previous is not None and previous.get("study_text") != spec.text:
            note = (
                f"{out} held the results of a study with other contents (from "
                f"{shown_path(previous.get('study_file'), 120)}); "
                f"results.csv, study.json and the plots now describe {spec.path} (the runs "
                "stored there are reused where their scenarios match)"
            )
            print(f"note: {note}", file=sys.stderr)

        def timings() -> dict[str, Any]:
            """study.json's timings, taken once the plots are written."""
            wall = time.perf_counter() - t0
            fast = computed and wall > 0
            return {
                "engine": engine,
                "versions": _versions(),
                "computed": computed,
                "reused": reused,
                "interrupted": interrupted,
                "wall_s": round(wall, 3),
                "sim_s_computed": round(sim_s, 3),
                "aggregate_realtime_factor": round(sim_s / wall, 2) if fast else None,
            }

        written = write_results(
            spec,
            points,
            tasks,
            store,
            out,
            previous=previous,
            meta=timings,
            draw_all=None
            if client is None
            else functools.partial(draw_on_cluster, client, warmed=warmed),
        )
    finally:
        if client is not None:
            close_client(client)
    wall_s = time.perf_counter() - t0
    if len(written.computed_on) > 1:
        mixed = (
            f"the runs were computed on {len(written.computed_on)} kinds of machine or library "
            "set (study.json, computed_on): each run is exact where it ran, but the same run "
            "on another kind can differ in its last digits (about 1e-12 relative)"
        )
        print(f"note: {mixed}", file=sys.stderr)
        note = f"{note}; {mixed}" if note else mixed
    return StudyOutcome(
        len(tasks), computed, reused, written.failed, interrupted, wall_s, sim_s, engine, note
    )
