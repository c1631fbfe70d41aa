"""Run every benchmark under tests/bench and print one JSON line each (``make bench``)."""

from __future__ import annotations

import os

from tests.bench import (
    bench_latency,
    bench_loop,
    bench_loop_cost,
    bench_loop_floor,
    bench_loop_instructions,
    bench_sensing,
    bench_study,
    bench_web,
)


def main() -> None:
    """Run the benchmarks in turn."""
    print(f"# {os.cpu_count()} CPUs")
    bench_sensing.main()
    bench_loop.main()
    bench_loop_cost.main()
    bench_loop_floor.main()
    bench_loop_instructions.main()
    bench_web.main()
    bench_latency.main()
    bench_study.main()


if __name__ == "__main__":
    main()
