"""Run a prepared scenario's methods, one after another or in parallel processes.

``run_method`` runs one method's loop to the end and returns its record and wall time;
``run_methods`` runs several, in spawned processes (one per core) when there is more than one
core and more than one method; Ctrl-C ends those at once and silently (``child_signals``).
Progress goes to a callback the caller gives (the command line prints it); this module prints
nothing.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

from twin.run.build import Prepared, build_loop
from twin.run.child_signals import children_start_ignoring_sigint
from twin.run.loop import Record

__all__ = ["MethodRun", "Progress", "processes_for", "run_method", "run_methods"]

Progress = Callable[[str, int, int], None]
"""progress(method, samples done, samples in all), called about every 2 s of wall time."""


class MethodRun(NamedTuple):
    """One method's finished run."""

    record: Record
    """Every sample, as arrays."""
    wall_s: float | None
    """Wall time of the run [s] (None where it means nothing, e.g. a run paced by a page)."""
    placement: Any = None
    """The tow as laid (``twin.run.placement.Placement``), where the run already made it (a
    recorded run writes it into its log); None: the report makes it."""


def run_method(
    prep: Prepared, method: str, progress: Progress | None = None, record: Path | None = None
) -> MethodRun:
    """One method's closed loop from start to end (record: write it as a cell log there,
    ``twin.run.recording``)."""
    t0 = time.perf_counter()
    loop = build_loop(prep, method)
    recorder = None
    samples = []
    last = t0
    try:
        if record is not None:
            from twin.run.recording import Recorder

            recorder = Recorder(record, prep, method, loop)
        while not loop.done:
            samples.append(loop.step())
            now = time.perf_counter()
            if progress is not None and now - last > 2.0:
                progress(method, loop.k, loop.n_total)
                last = now
    except BaseException:
        if recorder is not None:
            recorder.abort()  # what was recorded stays readable, with its summary
        raise
    finally:
        loop.close()
    rec = Record.from_samples(samples)
    laid = recorder.finish(rec) if recorder is not None else None
    return MethodRun(rec, time.perf_counter() - t0, laid)


def _worker(
    args: tuple[Prepared, str, Progress | None, Path | None],
) -> tuple[str, MethodRun]:
    prep, method, progress, record = args
    return method, run_method(prep, method, progress, record)


def processes_for(n_methods: int) -> int:
    """How many processes ``run_methods`` keeps busy for n methods run in parallel: one per
    method, at most one per core (one method, or one core: this process alone)."""
    return max(1, min(n_methods, os.cpu_count() or 1))


def run_methods(
    prep: Prepared,
    methods: tuple[str, ...] | None = None,
    *,
    parallel: bool = True,
    progress: Progress | None = None,
    record: dict[str, Path] | None = None,
) -> dict[str, MethodRun]:
    """Every method's run (default: the scenario's methods), in the order asked.

    parallel: spawned processes, one per core, when that can help; progress must then be a
    module-level function (it is sent to the workers). record: the methods whose run is written
    as a cell log, and where (``twin.run.recording.record_paths``).
    """
    record = record or {}
    keys = prep.scenario.methods if methods is None else methods
    n = processes_for(len(keys)) if parallel else 1
    if n > 1:
        ctx = mp.get_context("spawn")
        before = set(mp.active_children())
        with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
            try:
                with children_start_ignoring_sigint():  # the submissions start the workers
                    results = pool.map(_worker, [(prep, m, progress, record.get(m)) for m in keys])
                out = dict(results)
            except KeyboardInterrupt:  # the workers ignore it: end them, not wait for them
                for child in set(mp.active_children()) - before:
                    child.terminate()
                raise
    else:
        out = {m: run_method(prep, m, progress, record.get(m)) for m in keys}
    return {m: out[m] for m in keys}
