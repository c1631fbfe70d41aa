"""make bench writes its figures into docs/benchmarks.md's current section, with units and the
machine, and leaves the recorded history as it is."""

from __future__ import annotations

from pathlib import Path

import pytest

from docs import gen_benchmarks
from docs.sections import section
from tests.bench import run_all

LINES = [
    {"bench": "sensing", "machine": "x86_64", "sample_us": 210.5, "measurement_us": 120.1},
    {"bench": "loop_cost", "timing": "cell", "method": "pblf", "of_runs": 3, "sample_ms": 0.46},
    {"bench": "loop_cost", "timing": "cell", "method": "sots", "of_runs": 3, "sample_ms": 0.55},
    {"bench": "loop_instructions", "timing": "cell", "method": "pblf", "samples": 150,
     "instructions_per_sample_M": 1.9, "of_which_M": {"pybullet_rays": 0.1, "rest": 1.5}},
    {"bench": "latency_sweep", "margins_ms": {"pblf": 50, "pblf_ff": None}, "rmse_mm": {}},
    {"bench": "web", "failed": "RuntimeError: no Chromium"},
]  # fmt: skip
WHERE = {"started": "2026-12-24 10:00 UTC", "CPU": "AMD EPYC, 2 cores"}


def test_each_benchmark_gets_a_table_with_units_and_the_machine() -> None:
    """Every line is in the section, under its benchmark's title and command, each column with
    a unit (or a name), the machine listed first, and a failed benchmark named."""
    text = gen_benchmarks.render(LINES, WHERE)
    assert text.index("**CPU**: AMD EPYC, 2 cores") < text.index("###")
    assert "`python -m tests.bench.bench_loop_cost`" in text
    assert "| timing | method | runs [count] | sample [ms] |" in text
    assert "| cell | sots | 3 | 0.55 |" in text
    assert "| instructions [millions] | pybullet rays [millions] | rest [millions] |" in text
    assert "sample [us] | measurement [us]" in text
    assert "pblf 50 ms, pblf_ff beyond 1 s" in text
    assert "Not measured: RuntimeError: no Chromium." in text


def test_writing_replaces_only_the_current_section(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The history around the section is kept byte for byte; writing twice gives one section."""
    page = tmp_path / "benchmarks.md"
    original = gen_benchmarks.PAGE.read_text()
    page.write_text(original)
    monkeypatch.setattr(gen_benchmarks, "PAGE", page)
    gen_benchmarks.write(LINES, WHERE)
    gen_benchmarks.write(LINES, WHERE)
    text = page.read_text()
    assert text.count("<!-- begin current:") == 1
    assert "| cell | sots | 3 | 0.55 |" in section(text, "current")
    before, after = (
        original.split("<!-- begin current:")[0],
        original.split("<!-- end current -->")[1],
    )
    assert text.startswith(before) and text.endswith(after)


def test_make_bench_writes_the_page_and_names_a_failed_benchmark(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """run_all collects every benchmark's printed lines into the page, goes on past a failing
    benchmark, names it there and exits 1."""
    page = tmp_path / "benchmarks.md"
    page.write_text(gen_benchmarks.PAGE.read_text())
    monkeypatch.setattr(gen_benchmarks, "PAGE", page)
    monkeypatch.setattr(gen_benchmarks, "machine", lambda: dict(WHERE, load="low"))

    def fine() -> None:
        print('{"bench": "study", "whole_command_s": 15.1, "realtime_factor_study": 68.7}')

    def broken() -> None:
        raise RuntimeError("no Chromium")

    monkeypatch.setattr(run_all, "BENCHMARKS", (("study", fine), ("web", broken)))
    assert run_all.main([]) == 1
    current = section(page.read_text(), "current")
    assert "| 15.1 | 68.7 |" in current
    assert "Not measured: RuntimeError: no Chromium." in current
    assert "**load**: at the start low; at the end load average" in current
    assert '"bench": "study"' in capsys.readouterr().out
