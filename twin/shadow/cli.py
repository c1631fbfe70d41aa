"""The commands of shadow mode (design.md §18).

``app.py shadow [ADDRESS] [--shadow-scenario FILE.toml | --identified DIR] --out DIR`` follows a
cell's live stream headless: it prints the alarms as they come, and at the end (Ctrl-C,
``--duration``, or the stream silent for ``--end-when-silent``) writes DIR/summary.json (schema
``SHADOW_SCHEMA``: the residual per object and axis, as replay writes it, the stream's health, the
counts, the alarms); ``--record FILE.mcap`` keeps the session as a cell log with its residuals and
alarms. ``app.py serve --shadow [ADDRESS]`` does the same on the page's Shadow folder.

``app.py fake-cell LOG --to ADDRESS`` plays a cell log over the network as the cell would.

Exit codes: 0 done, 2 bad input (one ``error:`` line), 1 a bug, 130 after Ctrl-C in fake-cell.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import fields
from pathlib import Path
from typing import Any

from twin.model.errors import ScenarioError, TwinError
from twin.model.ranges import NumberRange
from twin.shadow.alarms import DEFAULT_RESIDUAL_MM, NOISE_FACTOR, Alarm, AlarmLimits, limit_range
from twin.shadow.feed import DEFAULT_ADDRESS, parse_address, parse_allow
from twin.shadow.runner import ShadowConfig

__all__ = [
    "add_shadow_options",
    "add_fake_cell_options",
    "shadow_config",
    "shadow_main",
    "fake_cell_main",
    "limit_flag",
]

RUN_RANGES = {
    "duration": NumberRange(0.0, 1e6, "s", lo_open=True),
    "end_when_silent": NumberRange(0.0, 3600.0, "s", lo_open=True),
}


def limit_flag(name: str) -> str:
    """The command-line flag of an alarm limit ('--alarm-residual-mm')."""
    return "--alarm-" + name.replace("_", "-")


def add_shadow_options(p: argparse.ArgumentParser, serve: bool) -> None:
    """The options of a shadow session (``serve``: behind ``--shadow``; else the address is the
    command's first word)."""
    where = (
        f"udp://HOST:PORT or tcp://HOST:PORT (default {DEFAULT_ADDRESS}; the twin binds only there)"
    )
    if serve:
        p.add_argument(
            "--shadow",
            nargs="?",
            const=DEFAULT_ADDRESS,
            metavar="ADDRESS",
            help=f"follow a cell's live stream on the page's Shadow folder: {where}",
        )
    else:
        p.add_argument("address", nargs="?", default=DEFAULT_ADDRESS, metavar="ADDRESS", help=where)
    p.add_argument(
        "--shadow-allow",
        metavar="HOST[,NET]",
        help="take the stream from these senders (IP addresses or networks, comma-separated); "
        "default: this machine only (loopback)",
    )
    p.add_argument(
        "--shadow-scenario",
        metavar="FILE.toml",
        help="the cell to compare the stream with (a scenario file); default: the nominal cell",
    )
    p.add_argument(
        "--identified",
        metavar="DIR",
        help="identify's folder: compare with its identified.toml, and set the residual alarm "
        f"to {NOISE_FACTOR:g} times the noise its summary.json found",
    )
    for f in fields(AlarmLimits):
        r = limit_range(f.name)
        default = (
            f"default {DEFAULT_RESIDUAL_MM:g} mm, or from --identified"
            if f.name == "residual_mm"
            else "default: the method's latency margin"
            if f.default is None
            else f"default {f.default:g} {r.unit}"
        )
        p.add_argument(
            limit_flag(f.name),
            metavar="X",
            help=f"{f.metadata['text']} this [{r.unit}], {r.text()} ({default})",
        )


def _number(flag: str, text: str, r: NumberRange) -> float:
    try:
        v = float(text)
    except ValueError:
        raise TwinError(f"{flag} must be a number {r.text()}, got {text[:40]!r}") from None
    if not r.contains(v):
        raise TwinError(f"{flag} must be {r.text()}, got {text[:40]}")
    return v


def _identified_noise(folder: Path) -> float:
    p = folder / "summary.json"
    from twin.files import UntrustedFileError, read_bytes

    try:
        doc = json.loads(read_bytes(p, 16 << 20))
        v = doc["identified"]["residual_after"]["head_position_mm"]
    except FileNotFoundError:
        raise TwinError(
            f"--identified {folder}: no summary.json (give identify's --out folder)"
        ) from None
    except (UntrustedFileError, OSError, ValueError, KeyError, TypeError) as e:
        raise TwinError(
            f"--identified {folder}: summary.json is not identify's ({type(e).__name__}); give "
            "the folder `app.py identify LOG --out DIR` wrote"
        ) from None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise TwinError(
            f"--identified {folder}: summary.json's head residual is not a positive number"
        )
    return float(v)


def shadow_config(args: argparse.Namespace, address: str) -> ShadowConfig:
    """The session the options describe (``TwinError`` naming the option otherwise)."""
    from twin.run.cli import option_message
    from twin.run.scenario_file import load_scenario_file

    a = parse_address(address)
    allow = parse_allow(args.shadow_allow)
    if args.shadow_scenario and args.identified:
        raise TwinError("give --shadow-scenario or --identified, not both")
    given: dict[str, Any] = {}
    for f in fields(AlarmLimits):
        text = getattr(args, f"alarm_{f.name}")
        if text is not None:
            given[f.name] = _number(limit_flag(f.name), text, limit_range(f.name))
    values: dict[str, Any] = {}
    source = "the nominal cell"
    try:
        if args.identified:
            folder = Path(args.identified)
            if not (folder / "identified.toml").is_file():
                raise TwinError(
                    f"--identified {args.identified}: no identified.toml there; give the folder "
                    "`app.py identify LOG --out DIR` wrote"
                )
            values = load_scenario_file(folder / "identified.toml").values
            source = str(folder / "identified.toml")
            limits = (
                AlarmLimits(**given)
                if "residual_mm" in given
                else AlarmLimits.from_noise(_identified_noise(folder), **given)
            )
        else:
            if args.shadow_scenario:
                values = load_scenario_file(args.shadow_scenario).values
                source = str(args.shadow_scenario)
            limits = AlarmLimits(**given)
    except ScenarioError as e:
        raise TwinError(option_message(e)) from None
    return ShadowConfig(a, allow, values, limits, source)


def _print_alarm(a: Alarm) -> None:
    print(f"shadow: {a.text()}", file=sys.stderr, flush=True)


def shadow_main(args: argparse.Namespace) -> int:
    """``app.py shadow``."""
    from twin.shadow.runner import ShadowSession

    try:
        if not args.out:
            raise TwinError("app.py shadow needs --out DIR (the folder for its summary.json)")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise TwinError(f"--out {args.out}: is a file; give a folder")
        out.mkdir(parents=True, exist_ok=True)
        duration = (
            None
            if args.duration is None
            else _number("--duration", args.duration, RUN_RANGES["duration"])
        )
        quiet = (
            None
            if args.end_when_silent is None
            else _number("--end-when-silent", args.end_when_silent, RUN_RANGES["end_when_silent"])
        )
        config = shadow_config(args, args.address)
        record = Path(args.record) if args.record else None
        session = ShadowSession(config, on_alarm=_print_alarm, record=record)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
        return 2
    print(
        f"shadow: listening on {session.feed.address} (senders: "
        f"{', '.join(str(n) for n in config.allow)}), comparing with {config.source}",
        file=sys.stderr,
        flush=True,
    )
    start = time.monotonic()
    interrupted = False
    try:
        while True:
            time.sleep(0.05)
            h = session.feed.health()
            if duration is not None and time.monotonic() - start >= duration:
                break
            if quiet is not None and h.silent_s is not None and h.silent_s >= quiet:
                break
            if session.error is not None:
                break
    except KeyboardInterrupt:
        interrupted = True
    session.stop()
    doc = session.summary()
    (out / "summary.json").write_text(json.dumps(doc, indent=1))
    for line in session.feed.health().lines():
        print(f"shadow: {line}", file=sys.stderr)
    res = doc["residual"]
    head = res["head"]
    print(
        f"shadow: {res['compared']:,} measurements compared; head residual RMSE "
        + ", ".join(f"{a} {v[next(iter(v))]:.4g}" for a, v in head.items())
        + f"; {sum(1 for a in doc['alarms'] if a['raised'])} alarms; wrote {out / 'summary.json'}"
        + (f" and {record}" if record else ""),
        file=sys.stderr,
    )
    if session.error is not None:
        return 1
    return 130 if interrupted else 0


def add_fake_cell_options(p: argparse.ArgumentParser) -> None:
    from twin.shadow.fake_cell import RANGES, FakeCellOptions

    p.add_argument("log", metavar="LOG", help="a cell log: FILE.mcap or the wide FILE.csv")
    p.add_argument(
        "--to",
        default=DEFAULT_ADDRESS,
        metavar="ADDRESS",
        help=f"where the twin listens (default {DEFAULT_ADDRESS})",
    )
    what = {
        "speed": "times real time",
        "loss": "share of the messages dropped",
        "jitter_ms": "each message delayed by a uniform draw up to this [ms]",
        "jump_mm": "a step added to the head's measured x [mm] (to see the residual alarm)",
        "jump_at_s": "when the step starts, on the log's clock [s]",
        "seed": "seed of the loss and jitter draws",
    }
    for name, r in RANGES.items():
        default = getattr(FakeCellOptions(), name)
        p.add_argument(
            "--" + name.replace("_", "-"),
            metavar="X",
            default=None,
            help=f"{what[name]}, {r.text()} (default {default:g})",
        )


def fake_cell_main(args: argparse.Namespace) -> int:
    """``app.py fake-cell``."""
    from twin.logs import CellLogError, read_cell_log
    from twin.shadow.fake_cell import RANGES, FakeCellOptions, play

    try:
        given: dict[str, Any] = {}
        for name, r in RANGES.items():
            text = getattr(args, name)
            if text is not None:
                v = _number("--" + name.replace("_", "-"), text, r)
                given[name] = int(v) if r.integer else v
        options = FakeCellOptions(**given)
        to = parse_address(args.to)
        log = read_cell_log(args.log)
    except (TwinError, CellLogError) as e:
        print(f"error: {e}".replace("--shadow ", "--to "), file=sys.stderr)
        return 2
    for w in log.warnings:
        print(f"warning: {w}", file=sys.stderr)
    span = float(log.t_s[-1] - log.t_s[0]) if log.n_joint_samples else 0.0
    print(
        f"fake-cell: playing {args.log} ({span:.1f} s of the cell, {log.n_joint_samples:,} joint "
        f"samples, {len(log.seq):,} measurements) to {to} at {options.speed:g}x",
        file=sys.stderr,
        flush=True,
    )
    try:
        done = play(log, to, options)
    except TwinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fake-cell: stopped", file=sys.stderr)
        return 130
    print(
        f"fake-cell: sent {done['sent']:,} messages, dropped {done['dropped']:,}", file=sys.stderr
    )
    return 0
