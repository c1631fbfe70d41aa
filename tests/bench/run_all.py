"""Run every benchmark under tests/bench, print one JSON line each and write their figures into
docs/benchmarks.md's current section (``make bench``; about 20 min on 2 cores).

A benchmark that fails is named in the page and on stderr, the others still run, and the command
then exits 1. ``--no-page`` leaves docs/benchmarks.md as it is.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import traceback
from collections.abc import Callable
from typing import Any, TextIO

from tests.bench import (
    bench_latency,
    bench_logs,
    bench_loop,
    bench_loop_cost,
    bench_loop_floor,
    bench_loop_instructions,
    bench_sensing,
    bench_shadow,
    bench_study,
    bench_web,
)

BENCHMARKS: tuple[tuple[str, Callable[[], None]], ...] = (
    ("sensing", bench_sensing.main),
    ("loop", bench_loop.main),
    ("loop_cost", bench_loop_cost.main),
    ("loop_floor", bench_loop_floor.main),
    ("loop_instructions", bench_loop_instructions.main),
    ("web", bench_web.main),
    ("latency_sweep", bench_latency.main),
    ("study", bench_study.main),
    ("logs", bench_logs.main),
    ("shadow", bench_shadow.main),
)
"""Each benchmark's name (of its first line) and its main, in the order they run."""


class _Tee:
    """Standard output that also keeps what is written."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self.text: list[str] = []

    def write(self, s: str) -> int:
        self.text.append(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks in turn; write the page; 1 when any failed."""
    from docs import gen_benchmarks

    args = sys.argv[1:] if argv is None else argv
    print(f"# {os.cpu_count()} CPUs", flush=True)
    where = gen_benchmarks.machine()  # the commit measured, the date and load it started with
    lines: list[dict[str, Any]] = []
    failed = 0
    for name, run in BENCHMARKS:
        tee = _Tee(sys.stdout)
        try:
            with contextlib.redirect_stdout(tee):  # type: ignore[type-var]
                run()
        except Exception as e:  # noqa: BLE001 (named in the page, the others still run)
            traceback.print_exc()
            failed += 1
            line = {"bench": name, "failed": f"{type(e).__name__}: {e}"}
            print(json.dumps(line), flush=True)
            tee.text.append(json.dumps(line) + "\n")
        lines += gen_benchmarks.read_lines("".join(tee.text))
    if "--no-page" not in args:
        where["load"] = f"at the start {where['load']}; at the end {gen_benchmarks.load_text()}"
        gen_benchmarks.write(lines, where)
        print(f"wrote the current figures of {gen_benchmarks.PAGE}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
