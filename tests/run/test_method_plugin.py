"""A method registered at run time, and no module edited, is in the command line's choices,
the delay stability check, a study's runs, a headless run and the page's method dropdown."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.control.toy_method import TOY
from twin.commands import main as app_main
from twin.control.method import MethodInfo
from twin.control.registry import registered_method
from twin.run.loop_stability import method_stability, scenario_stability
from twin.run.options import scenario_from_values
from twin.study.spec import load_study, study_tasks


@pytest.fixture
def toy() -> Iterator[MethodInfo]:
    method_stability.cache_clear()
    with registered_method(TOY) as info:
        yield info
    method_stability.cache_clear()


def test_the_command_line_takes_the_toy_and_runs_it(
    toy: MethodInfo, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --methods toy` runs it (in this process, where it is registered) and summary.json
    names it with its label; an unknown name's refusal lists the toy among the choices."""
    out = tmp_path / "o"
    code = app_main(["run", "--methods", toy.key, "--duration", "0.5", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["methods"]) == [toy.key]
    assert summary["methods"][toy.key]["label"] == toy.label
    assert (out / f"{toy.key}.csv").is_file()
    assert app_main(["plan", "--methods", "nope", "--out", str(tmp_path / "x")]) == 2
    assert f"choose from pblf, pblf_ff, nonc, sots, {toy.key}" in capsys.readouterr().err


def test_the_stability_check_and_a_study_take_the_toy(toy: MethodInfo, tmp_path: Path) -> None:
    """The scenario's stability checks hold a verdict for the toy, and a study of it makes its
    runs."""
    sc = scenario_from_values({"methods": f"pblf,{toy.key}"})
    from twin.model.cell import nominal_cell

    checks = scenario_stability(sc, nominal_cell())
    assert set(checks) == {"pblf", toy.key} and checks[toy.key].spectral_radius > 0
    study = tmp_path / "s.toml"
    study.write_text(f'[base]\nmethods = ["{toy.key}"]\n[grid]\nlatency_ms = [0, 30]\n')
    _, tasks = study_tasks(load_study(study))
    assert [t.method for t in tasks] == [toy.key, toy.key]


def test_the_page_lists_the_toy_and_its_gain(toy: MethodInfo) -> None:
    """The Run folder's method dropdown and Compare's list hold the toy's label, and the Gains
    folder has a field for its own gain (a real viser server, no page)."""
    import viser

    from twin.control.gains import Gains
    from twin.model.cell import nominal_cell
    from twin.web.panel.context import PanelContext
    from twin.web.panel.gains_folder import GainsFolder
    from twin.web.panel.run_folder import RunFolder

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        ctx = PanelContext(server, nominal_cell(), scene=None)  # type: ignore[arg-type]
        run = RunFolder(ctx, server.gui, "pblf")
        assert toy.label in run.method.options and toy.label in run.compare_shown.options
        assert run.key(toy.label) == toy.key
        gains = GainsFolder(ctx, server.gui, Gains(), run.labels)
        assert "k_toy" in gains.fields and gains.fields["k_toy"].label.startswith(
            "k_toy [-], [0,\u00a01.5]"
        )
    finally:
        server.stop()
