"""twin/study/plots.py: a study's plots name the methods as the web page does and label every
x axis with the swept option and its unit, taken from the option table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.figure
import pytest

from twin.control.registry import METHODS
from twin.model.pose_error import AXES
from twin.run.options import options
from twin.study.plots import axis_label, write_plots
from twin.study.spec import option_label, study_from_text


def test_option_labels_carry_the_option_table_s_units() -> None:
    """The label and unit of an option's axis are its entry's in the option table."""
    assert option_label("latency_ms") == ("Measurement latency", "ms")
    assert option_label("calib_error")[1] == "mm, deg"
    assert option_label("speed")[1] == "mm/s"
    assert axis_label("noise_scale") == "noise_scale [-]"
    assert axis_label("seed") == "seed"


def test_every_real_valued_study_option_has_a_unit() -> None:
    """No swept real number is plotted without its unit ('-' for a ratio)."""
    bare = [o.name for o in options() if o.kind == "number" and not option_label(o.name)[1]]
    assert bare == [] and len([o for o in options() if o.kind == "number"]) > 15


def _rows() -> list[dict[str, Any]]:
    rows = []
    for i, (cal, lat) in enumerate(
        [("0,0,0", "0"), ("0,0,0", "30"), ("12,0,0", "0"), ("12,0,0", "30")]
    ):
        for m in ("pblf", "pblf_ff"):
            row: dict[str, Any] = {"point": str(i), "calib_error": cal, "latency_ms": lat}
            row |= {"method": m, "seed": "0", "status": "ok"}
            for s in ("mae", "rmse", "steady", "max"):
                row |= {f"{s}_{a}": str(0.1 * (i + 1)) for a in AXES}
            rows.append(row)
    return rows


def test_plots_use_the_registry_s_labels_and_colours_and_label_the_x_axes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Legends say PBLF and PBLF-FF in the page's colours; every panel's x axis names the option
    and its unit; the map's axes too."""
    spec = study_from_text(
        '[base]\nmethods = ["pblf", "pblf_ff"]\n[grid]\ncalib_error = ["0,0,0", "12,0,0"]\n'
        "latency_ms = [0, 30]\n",
        tmp_path / "s.toml",
    )
    figures: list[matplotlib.figure.Figure] = []
    saved = matplotlib.figure.Figure.savefig

    def keep(fig: matplotlib.figure.Figure, *a: Any, **k: Any) -> None:
        figures.append(fig)
        saved(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    names = write_plots(spec, _rows(), tmp_path)
    assert names == [
        "metrics_calib_error.png",
        "metrics_latency_ms.png",
        "map_calib_error__latency_ms.png",
    ]
    metrics, _, heat = figures
    legend = metrics.axes[0].get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["PBLF", "PBLF-FF"]
    assert [ln.get_color() for ln in metrics.axes[0].get_lines()] == [
        METHODS["pblf"].color,
        METHODS["pblf_ff"].color,
    ]
    drawn = [ax for ax in metrics.axes if ax.get_lines()]
    assert len(drawn) == 24 and {ax.get_xlabel() for ax in drawn} == {"calib_error [mm, deg]"}
    maps = [ax for ax in heat.axes if ax.get_title()]
    assert [ax.get_title() for ax in maps] == ["PBLF", "PBLF-FF"]
    assert {(ax.get_xlabel(), ax.get_ylabel()) for ax in maps} == {
        ("calib_error [mm, deg]", "latency_ms [ms]")
    }
