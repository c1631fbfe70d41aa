"""README.md keeps its promises: it is short, it gives the two commands, its pictures name the
command that makes them, its example command lines are accepted, and its links lead somewhere."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from twin.commands import build_parser, modern_argv
from twin.study.spec import load_study
from twin.study.tune import load_tune

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_the_readme_is_under_250_lines() -> None:
    """The README is a front page, not a record: fewer than 250 lines."""
    assert len(README.splitlines()) < 250


def test_the_readme_gives_the_two_commands() -> None:
    """`make run` and `make test` are there as CI and a newcomer read them."""
    assert "\nmake run     # " in README
    assert "\nmake test    # " in README


def test_every_picture_names_the_command_that_makes_it() -> None:
    """Each picture is followed, within its caption, by a `python -m MODULE` command whose
    script writes that very file."""
    pictures = list(re.finditer(r"!\[[^\]]*\]\((docs/[\w./-]+\.png)\)", README))
    assert pictures
    for m in pictures:
        name = Path(m.group(1)).name
        assert (ROOT / m.group(1)).is_file(), m.group(1)
        caption = README[m.end() : m.end() + 400].split("\n\n", 2)[:2]
        commands = re.findall(r"`python -m ([\w.]+)", "\n".join(caption))
        assert commands, f"{name}: no `python -m ...` command in its caption"
        sources = [(ROOT / Path(*c.split("."))).with_suffix(".py").read_text() for c in commands]
        assert any(name in s for s in sources), f"{name}: {commands} do not write it"


def _example_lines() -> list[str]:
    lines = []
    for block in re.findall(r"```[a-z]*\n(.*?)```", README, flags=re.S):
        for line in block.splitlines():
            if line.startswith("python app.py "):
                lines.append(line.split("#", 1)[0].strip())
    return lines


@pytest.mark.parametrize("line", _example_lines())
def test_the_example_command_lines_are_accepted(line: str) -> None:
    """Each `python app.py ...` example parses with nothing left over, and a study or tuning
    file it names loads."""
    words, note = modern_argv(shlex.split(line)[2:])
    assert note == ""
    args, extra = build_parser().parse_known_args(words)
    assert extra == []
    if args.command == "study":
        load_study(ROOT / args.file)
    elif args.command == "tune":
        load_tune(ROOT / args.file)


def test_the_examples_cover_run_plan_study_and_tune() -> None:
    """One example of each command the README promises."""
    commands = {shlex.split(line)[2] for line in _example_lines()}
    assert {"run", "plan", "study", "tune"} <= commands


def test_every_link_leads_to_a_file() -> None:
    """Each relative link of the README names a file of the repository (anchors aside)."""
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    local = [link for link in links if not re.match(r"[a-z]+:", link)]
    assert local
    for link in local:
        assert (ROOT / link).exists(), link
