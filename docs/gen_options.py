"""Write the user guide's options reference from the option table: ``python -m docs.gen_options``.

Every scenario option is described once, in ``twin/run/options.py``; this script turns that table
(and the command line's own parser, for how each flag is spelled) into docs/guide/options.md, so
the page never repeats a label, unit or range by hand. ``python -m docs.gen_options --check``
exits 1 when the page on disk is not what the table gives (tests/docs/test_options_page.py does
the same). ``make docs`` runs it before building the site.
"""

from __future__ import annotations

import argparse
import html
import sys
from pathlib import Path
from typing import Any

from twin.run.option import GROUPS, Option
from twin.run.options import options, scenario_values
from twin.run.scenario import PRESETS, Scenario

DOCS = Path(__file__).resolve().parent
PAGE = DOCS / "guide" / "options.md"
COMMAND = "python -m docs.gen_options"


def _cell(text: str) -> str:
    """Text for a table cell: a pipe would end the cell, so it is written as its entity (which
    GitHub and the site both show as a pipe)."""
    return text.replace("|", "&#124;").replace("\n", " ")


def _code(text: str) -> str:
    """Code in a table cell (as HTML, since a code span would show an entity as typed)."""
    return "<code>" + html.escape(text, quote=False) + "</code>"


def _value(v: Any, opt: Option) -> str:
    """A default value as a file writes it, with the option's unit."""
    if v is None:
        return opt.zero_means or "not set"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, tuple | list) and opt.parts:
        by_unit: dict[str, list[str]] = {}
        for x, (_, rng) in zip(v, opt.parts, strict=True):
            by_unit.setdefault(rng.unit, []).append(f"{x:g}")
        return "; ".join(f"{', '.join(xs)} {u}".rstrip() for u, xs in by_unit.items())
    if isinstance(v, tuple | list):
        return ", ".join(str(x) for x in v)
    if isinstance(v, float):
        v = f"{v:g}"
    text = str(v)
    unit = opt.unit if opt.unit not in ("", "-") and opt.kind in ("number", "integer") else ""
    return f"{text} {unit}".rstrip()


def _flags() -> dict[str, str]:
    """Each option's flag as ``app.py run --help`` writes it, with its value's name."""
    from twin.commands import build_parser

    top = build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    run = sub.choices["run"]
    fmt = run._get_formatter()
    out = {}
    for action in run._actions:
        for flag in action.option_strings:
            if flag.startswith("--"):
                out[flag] = fmt._format_action_invocation(action)
    return out


def _accepted(opt: Option) -> str:
    """What values the option takes, in words."""
    text = opt.range_text()
    if opt.kind in ("name", "names") and opt.choices is not None:
        names = ", ".join(f"`{c}`" for c in opt.choices())
        if opt.kind == "names":
            return f"a list of {names}"
        extra = {"trajectory": "a CSV or JSON course file", "mandrel": "a mesh file"}
        return f"{names}, or {extra.get(opt.name, 'a file')}"
    if opt.kind == "choice" and opt.choices is not None:
        return ", ".join(f"`{c}`" for c in opt.choices())
    if opt.kind == "flag":
        return "true or false"
    return text


def render() -> str:
    """The whole page."""
    flags = _flags()
    default = Scenario()
    lines = [
        "# Scenario options",
        "",
        f"<!-- written by {COMMAND} from twin/run/options.py; do not edit by hand -->",
        "",
        "Every setting of a run, in one table per group. The same names serve every face of the",
        "twin: `app.py run` and `app.py plan` take each as `--name` (dashes for underscores);",
        "scenario files, a study's `[base]`, `[grid]` and `[random]` and a tuning's `[base]`",
        "take it as a key (underscores); the page shows the ones marked *page* as fields of the",
        "folder of the same group; summary.json's `scenario` block records them by name.",
        "A value outside its range is refused with one line naming the option, the range and",
        "the value; nothing is clamped. Options are applied in the order of these tables (the",
        "preset first, a timing profile before the single figures that change it), whatever",
        "the order they were written in.",
        "",
        "*Default* is the value of a run with no preset and no options (`app.py run --out DIR`).",
        "Options marked *in timing* change one figure of the timing profile: scenario.toml",
        "and summary.json write the whole profile under `timing` rather than the option itself.",
        "",
    ]
    for group, title in GROUPS.items():
        opts = [o for o in options() if o.group == group]
        if not opts:
            continue
        lines += [
            f"## {title}",
            "",
            "| key | command line | what it is | accepted values | default | page |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for o in opts:
            what = f"**{o.label}**" + (f" [{o.unit}]" if o.unit and o.unit != "-" else "")
            what += f": {o.help}"
            if not o.saved:
                what += " (*in timing*)" if o.group == "timing" else " (not saved)"
            lines.append(
                "| "
                + " | ".join(
                    _cell(c)
                    for c in (
                        f"`{o.name}`",
                        _code(flags.get(o.flag, o.flag)),
                        what,
                        _accepted(o),
                        _value(o.get(default), o),
                        "page" if o.page else "",
                    )
                )
                + " |"
            )
        lines.append("")
    base = scenario_values(default)
    lines += [
        "## Presets",
        "",
        '`--preset NAME` (or `preset = "NAME"` in a file) starts from one of the paper\'s',
        "scenarios; options given beside it override its values. What each preset sets",
        "differently from the default:",
        "",
        "| preset | " + " | ".join(f"`{p}`" for p in sorted(PRESETS)) + " |",
        "| --- | " + " | ".join("---" for _ in PRESETS) + " |",
    ]
    values = {p: scenario_values(Scenario.from_preset(p)) for p in sorted(PRESETS)}
    keys = [k for k in base if any(values[p].get(k) != base.get(k) for p in values)]
    for p in values:
        keys += [k for k in values[p] if k not in base and k not in keys and k != "preset"]
    by_name = {o.name: o for o in options()}
    for k in keys:
        o = by_name[k]
        cells = []
        for p in sorted(PRESETS):
            v = values[p].get(k)
            cells.append(
                _value(tuple(v) if isinstance(v, list) else v, o)
                if v != base.get(k)
                else "(default)"
            )
        lines.append(f"| `{k}` | " + " | ".join(_cell(c) for c in cells) + " |")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Write the page, or with --check say whether it is current (exit 1 when not)."""
    args = sys.argv[1:] if argv is None else argv
    text = render()
    if "--check" in args:
        if PAGE.read_text() != text:
            print(f"{PAGE.relative_to(DOCS.parent)} is stale: run {COMMAND}", file=sys.stderr)
            return 1
        return 0
    PAGE.parent.mkdir(parents=True, exist_ok=True)
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(DOCS.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
