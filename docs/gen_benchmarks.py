"""The current figures of docs/benchmarks.md, written from the benchmarks' own lines.

``make bench`` (``python -m tests.bench.run_all``) runs every benchmark, each printing one JSON
line per figure set, and hands the lines to ``write``, which replaces the page's ``current``
section with them: one table per benchmark, every column with its unit, and the machine they
were measured on (its CPU, cores, memory, Python, the project's version and commit, and which
arithmetic was compiled). The rest of the page, the recorded history, is left as it is.
``python -m docs.gen_benchmarks LINES.jsonl`` writes the section from lines saved earlier.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from docs.sections import with_section

DOCS = Path(__file__).resolve().parent
PAGE = DOCS / "benchmarks.md"
COMMAND = "make bench"

TITLES = {
    "sensing": ("One sensing and estimation sample, both objects", "python -m tests.bench.bench_sensing"),
    "loop": ("The closed loop per 30 ms sample, split by stage, fastest of 3 runs (paper-sim)", "python -m tests.bench.bench_loop"),
    "loop_parallel": ("Three methods side by side in parallel processes (paper-sim, cell timing)", "python -m tests.bench.bench_loop"),
    "loop_cost": ("The closed loop's cost per sample, median of runs (paper-sim)", "python -m tests.bench.bench_loop_cost"),
    "startup": ("A headless run's start-up to its first loop sample", "python -m tests.bench.bench_loop_cost"),
    "end_to_end": ("`app.py run --out DIR --methods pblf`, end to end", "python -m tests.bench.bench_loop_cost"),
    "loop_floor": ("The floor: time inside pybullet and the imports no Python work can avoid", "python -m tests.bench.bench_loop_floor"),
    "parallel_scaling": ("The same loop in one process and in one per core at once", "python -m tests.bench.bench_loop_floor"),
    "loop_instructions": ("Instructions per sample, counted by callgrind (paper-sim)", "python -m tests.bench.bench_loop_instructions"),
    "web": ("The web twin with Chromium pages connected, PBLF at real time", "python -m tests.bench.bench_web"),
    "latency_sweep": ("Course RMSE against measurement latency", "python -m tests.bench.bench_latency"),
    "study": ("The robustness study (examples/robustness_study.toml), the whole command", "python -m tests.bench.bench_study"),
    "record_cost": ("What `--record` costs: a loop's CPU per sample and the default run's wall time", "python -m tests.bench.bench_logs"),
    "ten_minutes": ("A 10-minute log (19,400 samples): recorded, replayed, identified", "python -m tests.bench.bench_logs"),
    "shadow_rate": ("Shadow mode fed at 5x a cell's rate over UDP (about 330 messages a second)", "python -m tests.bench.bench_shadow"),
    "shadow_malformed": ("Shadow mode sent 1,000 malformed datagrams of each kind", "python -m tests.bench.bench_shadow"),
}  # fmt: skip
"""Benchmark line name -> (what it measures, the command that prints it)."""

HEADERS = {
    "of_runs": "runs [count]",
    "samples": "samples [count]",
    "cpus": "CPUs [count]",
    "workers": "workers [count]",
    "pages": "pages [count]",
    "timing": "timing",
    "method": "method",
    "methods": "methods",
    "realtime_factor": "real-time factor [x]",
    "loop_over_bare_pybullet": "loop / bare pybullet stepping [x]",
    "scaling": "work done / one process's [x]",
    "sim_over_wall": "simulated / wall time [x]",
    "best_realtime_factor": "best real-time factor [x]",
    "realtime_factor_course": "real-time factor, course [x]",
    "realtime_factor_simulated": "real-time factor, simulated [x]",
    "realtime_factor_whole_command": "real-time factor, whole command [x]",
    "realtime_factor_study": "real-time factor, study [x]",
    "simulated_s_each": "simulated, each [s]",
}
"""Column headers of keys whose unit is not in their name's ending."""

UNITS = (
    ("_ms_per_sample", "ms per sample"),
    ("_per_sample_M", "millions"),
    ("_us", "us"),
    ("_ms", "ms"),
    ("_s", "s"),
    ("_M", "millions"),
    ("_hz", "Hz"),
    ("_pct", "%"),
    ("_mm", "mm"),
    ("_mb", "MiB"),
)
"""Key ending -> unit."""


def header(key: str) -> str:
    """A column's header: its name in words and its unit."""
    if key in HEADERS:
        return HEADERS[key]
    for end, unit in UNITS:
        if key.endswith(end):
            return f"{key[: -len(end)].replace('_', ' ')} [{unit}]"
    return key.replace("_", " ")


def _flat(line: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in line.items():
        if k == "bench":
            continue
        if isinstance(v, dict) and k.startswith("of_which"):
            unit = k[len("of_which") :]
            for sub, x in v.items():
                out[f"{sub}{unit}"] = x
        else:
            out[k] = v
    return out


def _text(v: Any) -> str:
    if isinstance(v, list):
        return ", ".join(_text(x) for x in v)
    if isinstance(v, float):
        return f"{v:g}"
    if v is None:
        return "-"
    return str(v).replace("|", "&#124;")


def machine() -> dict[str, str]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    memory = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                memory = f"{int(line.split()[1]) / 2**20:.1f} GiB"
                break
    except OSError:
        pass
    root = DOCS.parent
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=root
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "twin", "planner", "app.py"],
        capture_output=True,
        text=True,
        cwd=root,
    ).stdout.strip()
    from twin.run.machine import computed_on

    return {
        "started": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "CPU": f"{cpu}, {os.cpu_count()} cores" + (f", {memory}" if memory else ""),
        "system": platform.platform(),
        "commit": (commit or "unknown") + (" with uncommitted changes" if dirty else ""),
        "computed on": computed_on(),
        "load": load_text(),
    }


def load_text() -> str:
    """The system's load averages now, in words."""
    return (
        "load average over the last 1, 5 and 15 min "
        + ", ".join(f"{x:.1f}" for x in os.getloadavg())
        + f" (on {os.cpu_count()} cores: more than that means the benchmarks shared them)"
    )


def render(lines: Iterable[dict[str, Any]], where: dict[str, str]) -> str:
    """The current section's body: the machine, then one table per benchmark."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for line in lines:
        groups.setdefault(str(line.get("bench", "?")), []).append(line)
    out = ["Measured by `make bench`, on:", ""]
    out += [f"- **{k}**: {v}" for k, v in where.items()]
    out.append("")
    for name, rows in groups.items():
        title, command = TITLES.get(name, (name, "make bench"))
        out += [f"### {title}", "", f"`{command}`", ""]
        if any("failed" in r or "skipped" in r for r in rows):
            for r in rows:
                out.append(f"Not measured: {r.get('failed') or r.get('skipped')}.")
            out.append("")
            continue
        if name == "latency_sweep":
            margins = rows[0].get("margins_ms", {})
            out += [
                "Written to docs/latency_sweep.csv and docs/latency_sweep.png; the table is on "
                "the results page. Predicted latency margins: "
                + ", ".join(
                    f"{m} {'beyond 1 s' if v is None else f'{v} ms'}" for m, v in margins.items()
                )
                + ".",
                "",
            ]
            continue
        flat = [_flat(r) for r in rows]
        keys = list(dict.fromkeys(k for r in flat for k in r))
        out.append("| " + " | ".join(header(k) for k in keys) + " |")
        out.append("| " + " | ".join("---" for _ in keys) + " |")
        for r in flat:
            out.append("| " + " | ".join(_text(r.get(k)) for k in keys) + " |")
        out.append("")
    return "\n".join(out)


def write(lines: Iterable[dict[str, Any]], where: dict[str, str] | None = None) -> None:
    """Replace docs/benchmarks.md's current section with these lines' figures."""
    body = render(list(lines), where or machine())
    PAGE.write_text(with_section(PAGE.read_text(), "current", COMMAND, body))


def read_lines(text: str) -> list[dict[str, Any]]:
    """The JSON lines of a benchmark's output (other lines, such as '# 2 CPUs', left out)."""
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
    return out


if __name__ == "__main__":
    write(read_lines(Path(sys.argv[1]).read_text()))
    print(f"wrote the current figures of {PAGE.relative_to(DOCS.parent)}")
