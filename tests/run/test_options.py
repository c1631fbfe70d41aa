"""The option table is the one description of every scenario option: a throwaway entry added to
it is at once an option of the command line, a key of study files, a field of its page folder
and a key of summary.json and scenario.toml, with no other module edited."""

from __future__ import annotations

import ast
import json
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from twin.commands import main as app_main
from twin.model.ranges import NumberRange
from twin.run.option import Option
from twin.run.options import extra_option, option, options, scenario_from_values, scenario_values
from twin.run.scenario import Scenario
from twin.run.scenario_file import scenario_file_from_text, scenario_toml
from twin.study.spec import load_study, option_label, study_tasks

NOISE_PCT = Option(
    "noise_pct",
    "Sensor noise share",
    "the photogrammetry pixel noise as a share of its nominal figure",
    "errors",
    "number",
    lambda sc: round(sc.noise_scale * 100.0, 9),
    lambda sc, v, _: replace(sc, noise_scale=v / 100.0),
    unit="%",
    range=NumberRange(0.0, 1000.0, "%"),
    step=5.0,
    page=True,
    field="noise_scale_pct",
)
"""A throwaway option: the noise scale written in percent."""


@pytest.fixture
def noise_pct() -> Iterator[Option]:
    with extra_option(NOISE_PCT) as o:
        yield o


def test_a_throwaway_option_is_a_command_line_option_with_its_range(
    noise_pct: Option, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --noise-pct 50` runs with half the noise and writes the option into summary.json
    and scenario.toml; 5000 is refused with the option's range; --help lists it."""
    out = tmp_path / "o"
    args = ["run", "--noise-pct", "50", "--methods", "pblf", "--duration", "0.3", "--out", str(out)]
    assert app_main(args) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"]["noise_pct"] == 50.0 and summary["scenario"]["noise_scale"] == 0.5
    toml = (out / "scenario.toml").read_text()
    assert "noise_pct = 50.0" in toml
    assert app_main(["run", "--noise-pct", "5000", "--out", str(tmp_path / "x")]) == 2
    assert "--noise-pct must be in [0, 1000] %, got 5000" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        app_main(["run", "--help"])
    assert "--noise-pct %" in capsys.readouterr().out


def test_a_throwaway_option_is_a_study_key_with_its_label(
    noise_pct: Option, tmp_path: Path
) -> None:
    """A study sweeping noise_pct makes one point per value, parsed directly to the scenario,
    and its plots label the axis with the option's label and unit."""
    study = tmp_path / "s.toml"
    study.write_text('[base]\nmethods = ["pblf"]\n[grid]\nnoise_pct = [50, 200]\n')
    points, tasks = study_tasks(load_study(study))
    assert [t.scenario.noise_scale for t in tasks] == [0.5, 2.0]
    assert option_label("noise_pct") == ("Sensor noise share", "%")
    study.write_text("[grid]\nnoise_pct = [50, -1]\n")
    with pytest.raises(Exception, match=r"key grid.noise_pct: value -1: noise_pct must be in"):
        load_study(study)


def test_a_throwaway_option_is_a_field_of_its_page_folder(noise_pct: Option) -> None:
    """The Injected errors folder, built while the option is in the table, has its field with
    the option's label, range and step (a real viser server, no page)."""
    import viser

    from twin.model.cell import nominal_cell
    from twin.web.panel.context import PanelContext
    from twin.web.panel.option_folders import ErrorsFolder

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
        folder = ErrorsFolder(ctx, server.gui, Scenario())
        field = folder.fields.fields["noise_pct"][0]
        assert field.label == "Sensor noise share [%], [0,\u00a01000]" and field.step == 5.0
        assert field.value == 100.0
    finally:
        server.stop()


def test_every_saved_option_comes_back_from_scenario_toml() -> None:
    """scenario.toml written from a scenario of non-default values reads back to the same
    scenario, and to the same values of every saved option."""
    sc = scenario_from_values(
        {
            "preset": "paper-exp",
            "calib_error": "-20,20,1,0.1,0,-0.2",
            "latency_ms": 40,
            "accel_scale": 2,
            "arm_tau_ms": 25,
            "gains": "sim",
            "tow_width": 5,
            "ply": 2,
            "duration": 4,
            "seed": 7,
            "joint_motion": "pybullet",
        }
    )
    back = scenario_from_values(scenario_file_from_text(scenario_toml(sc), Path("x.toml")).values)
    assert back == sc and scenario_values(back) == scenario_values(sc)


def test_a_study_or_tuning_file_read_as_a_scenario_names_its_command() -> None:
    """The example study and tuning files, given where a scenario goes, are refused with one
    message that says which command runs them (it listed base, grid and tune as unknown
    options)."""
    from twin.run.scenario_file import ScenarioFileError

    root = Path(__file__).resolve().parents[2]
    for name, words in (
        ("examples/robustness_study.toml", "a study file (its [base] and [grid] tables)"),
        ("examples/tuning/pblf_cell.toml", "a tuning file (its [tune] table)"),
    ):
        path = root / name
        with pytest.raises(ScenarioFileError) as e:
            scenario_file_from_text(path.read_text(encoding="utf-8"), path)
        verb = "study" if "study" in words else "tune"
        assert words in str(e.value) and f"app.py {verb} {path.name} --out DIR" in str(e.value)
        assert "unknown option" not in str(e.value)


def _strings(text: str) -> set[str]:
    """The string constants of a module's code (docstrings left out)."""
    tree = ast.parse(text)
    docs = {
        id(node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
    }
    return {
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs
    }


def test_each_option_s_words_are_written_once() -> None:
    """No option's label is a string of the code anywhere in twin/ or planner/ but the option
    table (alone, or with its unit: 'Tow width [mm]'), and the page's modules hold no ranges of
    their own (they take them from the options)."""
    root = Path(__file__).resolve().parents[2]
    sources = {
        p: p.read_text()
        for p in [*root.glob("twin/**/*.py"), *root.glob("planner/**/*.py")]
        if p.name != "options.py"
    }
    strings = {p: _strings(text) for p, text in sources.items()}
    for o in options():
        if o.page:
            where = [
                str(p.relative_to(root))
                for p, found in strings.items()
                if any(x == o.label or x.startswith(f"{o.label} [") for x in found)
            ]
            assert where == [], (o.name, where)
    for p, text in sources.items():
        if "twin/web" in str(p):
            assert "NumberRange(" not in text, p
    assert option("latency_ms").label == "Measurement latency"


def test_no_module_of_twin_or_planner_is_over_700_lines() -> None:
    """Every module stays small enough to read (design.md §13)."""
    root = Path(__file__).resolve().parents[2]
    long = {
        str(p.relative_to(root)): n
        for p in [*root.glob("twin/**/*.py"), *root.glob("planner/**/*.py")]
        if (n := len(p.read_text().splitlines())) > 700
    }
    assert long == {}
