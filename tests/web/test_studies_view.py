"""The Studies folder: a study's results folder opens on the page with its numbers and plots; a
folder that is not one gives a clear message and the open study stays."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.browser import app_server
from twin.study.results import read_results, write_results
from twin.study.runs import METRIC_COLUMNS, failed_row
from twin.study.spec import load_study, study_tasks
from twin.study.store import ResultStore
from twin.web.studies_view import StudiesView, plot_label, study_markdown


def _results(tmp_path: Path) -> Path:
    """A results folder written by the study's own writer from stored rows (made-up numbers: the
    view is under test, not the loop)."""
    study = tmp_path / "<b>bold.toml"  # a legal file name with markup in it
    study.write_text(
        '[base]\nmethods = ["pblf", "pblf_ff"]\n[grid]\nlatency_ms = [0, 30]\n'
        'calib_error = ["0,0,0", "12,0,0"]\n'
    )
    spec = load_study(study)
    points, tasks = study_tasks(spec)
    store = ResultStore(tmp_path / "out" / "runs")
    for i, t in enumerate(tasks):
        row = failed_row("ok")
        scale = 5.0 if t.method == "pblf" else 0.2
        row |= dict.fromkeys(METRIC_COLUMNS, scale * (1 + i / 10))
        row |= {"sim_s": 7.0, "wall_s": 0.5}
        store.put(t.key, row)
    write_results(spec, points, tasks, store, tmp_path / "out", {"engine": "test", "wall_s": 1})
    return tmp_path / "out"


def test_the_summary_gives_each_methods_mean_and_worst(tmp_path: Path) -> None:
    """Mean and worst position RMSE per method, with the method's label."""
    doc, rows = read_results(_results(tmp_path))
    text = study_markdown(doc, rows)
    assert "4 point(s), 8 run(s), 8 finished, 0 failed" in text
    assert "| PBLF | 4 |" in text and "| PBLF-FF | 4 |" in text
    pblf = next(ln for ln in text.splitlines() if ln.startswith("| PBLF |"))
    # 5 x (1.0, 1.2, 1.4, 1.6): mean 6.5, worst 8 at point 3, named by its swept values.
    assert "| 6.50 | 8.00 | 3 (latency\\_ms 30\\, calib\\_error 12\\,0\\,0) |" in pblf
    assert "results.csv holds" not in text


def test_fewer_rows_than_study_json_counts_are_pointed_out(tmp_path: Path) -> None:
    """A results.csv cut short (or edited) against its study.json: the summary says so."""
    out = _results(tmp_path)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:4]))
    doc, rows = read_results(out)
    assert "results.csv holds 3 row(s), study.json counts 8 finished run(s)" in study_markdown(
        doc, rows
    )


class _Handle:
    """A stand-in for a viser widget: the attributes the view sets, and its callbacks."""

    def __init__(self, value: Any = None) -> None:
        self.value, self.content, self.options, self.visible, self.image = value, "", (), True, None
        self.callbacks: list[Any] = []

    def on_click(self, fn: Any) -> Any:
        self.callbacks.append(fn)
        return fn

    on_update = on_click


class _Gui:
    def add_text(self, *a: Any, **k: Any) -> _Handle:
        return _Handle("")

    def add_dropdown(self, _label: str, options: Any, initial_value: Any) -> _Handle:
        return _Handle(initial_value)

    def add_button(self, *a: Any, **k: Any) -> _Handle:
        return _Handle()

    add_markdown = add_image = add_button


def _view(root: Path) -> tuple[StudiesView, list[tuple[str, str, bool]]]:
    said: list[tuple[str, str, bool]] = []
    view = StudiesView(
        _Gui(), lambda _c, title, body, red: said.append((title, body, red)), root=root
    )
    return view, said


class _Event:
    client = "page A"


def test_the_plot_dropdown_says_what_each_plot_shows_and_shows_the_one_picked(
    tmp_path: Path,
) -> None:
    """The dropdown lists each plot by what it shows; picking one shows that file."""
    out = _results(tmp_path)
    view, said = _view(tmp_path)
    assert view.open_folder(str(out))
    assert view.plot.options == (
        "all metrics vs latency_ms",
        "all metrics vs calib_error",
        "map latency_ms x calib_error",
    )
    assert view.plot.value == view.plot.options[0] and view.image.visible
    assert view.enlarge.visible  # how to see it full size, shown with the plot
    first = view.image.image
    view.plot.value = view.plot.options[2]
    view.plot.callbacks[0](_Event())
    assert view.image.visible and view.image.image.shape != first.shape
    assert plot_label("other.png") == "other.png"
    assert [t for t, _, _ in said] == ["Study opened"]


def test_opening_a_study_tells_the_other_pages(tmp_path: Path) -> None:
    """The Studies folder is shared: the other pages are told which folder it now shows."""
    out = _results(tmp_path)
    others: list[tuple[Any, str, str]] = []
    view = StudiesView(
        _Gui(),
        lambda *_: None,
        lambda client, title, body, _red: others.append((client, title, body)),
        root=tmp_path,
    )
    view.path.value = str(out)
    view.open.callbacks[0](_Event())
    assert others == [
        (
            "page A",
            "Study opened on another page",
            f"the Studies folder (shared by every page) now shows {out}",
        )
    ]
    assert not view.open_folder(str(tmp_path / "nowhere"), "page A") and len(others) == 1


def test_a_blank_path_a_file_and_a_missing_folder_each_get_their_own_message(
    tmp_path: Path,
) -> None:
    """Blank: give a folder; a file: the folder that holds it; missing: does not exist; and the
    study opened before stays."""
    out = _results(tmp_path)
    view, said = _view(tmp_path)
    assert view.open_folder(str(out))
    summary = view.summary.content
    assert not view.open_folder("   ")
    assert not view.open_folder(str(out / "results.csv"))
    assert not view.open_folder(str(tmp_path / "nowhere"))
    assert [t for t, _, red in said] == ["Study opened"] + ["Study not opened"] * 3
    kept = f"; {out} stays open"
    assert said[1][1] == "give a results folder (a study's --out DIR)" + kept
    assert said[2][1] == (
        f"{out / 'results.csv'} is a file; give the folder that holds it ({out})" + kept
    )
    assert said[3][1].endswith("nowhere does not exist on the machine serving this page" + kept)
    assert view.summary.content == summary and "Folder: " in summary


def test_a_first_plot_that_cannot_be_shown_is_said_in_the_opening_notification(
    tmp_path: Path,
) -> None:
    """A missing or corrupt first plot: 'Study opened, its plot not shown' (red) with the file
    and the reason, instead of a blank image under a green 'Study opened'."""
    out = _results(tmp_path)
    first = read_results(out)[0]["plots"][0]
    view, said = _view(tmp_path)
    (out / first).write_bytes(b"not a png")
    assert view.open_folder(str(out))
    (out / first).unlink()
    assert view.open_folder(str(out))
    assert [(t, red) for t, _, red in said] == [("Study opened, its plot not shown", True)] * 2
    assert f"{first} cannot be read as an image" in said[0][1]
    assert f"{first} is not in the folder" in said[1][1]
    assert view.image.visible is False and view.enlarge.visible is False


def test_nothing_outside_the_studies_root_is_opened_or_looked_at(tmp_path: Path) -> None:
    """Outside the root (absolute, through '..' or a link), a folder that exists and one that
    does not get the same refusal, which names the root and --studies-root; a relative path
    starts at the root."""
    root, elsewhere = tmp_path / "root", tmp_path / "elsewhere"
    root.mkdir()
    elsewhere.mkdir()
    out, outside = _results(root), _results(elsewhere)
    (root / "link").symlink_to(outside)
    view, said = _view(root)
    assert view.open_folder(out.name)  # relative: under the root
    for text in (
        str(outside),
        str(tmp_path / "nowhere"),
        "../elsewhere/out",
        "link",
        "/etc/passwd",
    ):
        assert not view.open_folder(text)
        assert said[-1] == (
            "Study not opened",
            f"{text} is outside {root}, the folder this twin opens studies from; move the "
            f"results there, or start the twin with --studies-root DIR; {out} stays open",
            True,
        )
    assert [t for t, _, _ in said].count("Study opened") == 1
    assert "root\\/out" in view.summary.content.split("\n")[0]  # the open study stays shown


@pytest.mark.browser
def test_a_study_opens_on_the_page_and_a_wrong_folder_is_refused(
    open_page: Callable[..., Any], tmp_path: Path
) -> None:
    """Give the folder, Open: the summary and the first plot appear; then a folder without a
    study: a red notification, and the summary of the open study stays."""
    out = _results(tmp_path)
    with app_server("--studies-root", str(tmp_path)) as (url, _proc):
        page = open_page(url, ready=re.compile(r"^status: "), timeout=60_000)
        page.get_by_text("Studies", exact=True).first.click()
        # viser's text inputs are not tied to their label (its for= names another id): the
        # first input after the label.
        field = page.locator("xpath=//label[text()='Results folder']/following::input[1]")
        field.fill(str(out))
        field.press("Enter")
        page.get_by_role("button", name="Open the study").click()
        page.get_by_text(re.compile(r"4 point\(s\), 8 run\(s\)")).first.wait_for(timeout=20_000)
        page.get_by_text("Study opened").first.wait_for(timeout=10_000)
        page.locator("img[src^='blob:'], img[src^='data:']").first.wait_for(timeout=20_000)
        # The study file's name with markup in it shows as text, never as HTML.
        assert page.locator("b", has_text="bold").count() == 0
        page.get_by_text("<b>bold.toml").first.wait_for(timeout=5_000)
        field.fill(str(tmp_path))
        field.press("Enter")
        page.get_by_role("button", name="Open the study").click()
        page.get_by_text("Study not opened").first.wait_for(timeout=10_000)
        assert page.get_by_text(re.compile(r"4 point\(s\), 8 run\(s\)")).first.is_visible()
        page.close()  # before the server stops, as a user leaves


def _edit_doc(out: Path, **fields: Any) -> None:
    import json

    doc = json.loads((out / "study.json").read_text())
    (out / "study.json").write_text(json.dumps(doc | fields))


def test_values_of_study_json_that_are_markup_are_refused_never_rendered(tmp_path: Path) -> None:
    """A study.json whose wall_s (or engine, seeds) is markup is refused by field; the summary
    shows counts and times only as numbers, so no value from the folder reaches the page as
    HTML or as an image the server would read."""
    out = _results(tmp_path)
    good = (out / "study.json").read_text()
    view, said = _view(tmp_path)
    for field, value in (
        ("wall_s", '<iframe srcdoc="<script>parent.alert(12)</script>"></iframe>'),
        ("wall_s", f"![x]({tmp_path / 'outside.png'})"),
        ("interrupted", "<b>yes</b>"),
        ("seeds", ["<img src=x onerror=alert(1)>"]),
    ):
        (out / "study.json").write_text(good)
        _edit_doc(out, **{field: value})
        assert not view.open_folder(str(out))
        assert said[-1][0] == "Study not opened"
        assert f"study.json, field {field}: must be" in said[-1][1]
    # study_markdown on its own (given any dict) shows a non-number as '?', text as text.
    (tmp_path / "again").mkdir()
    doc, rows = read_results(_results(tmp_path / "again"))
    doc |= {"wall_s": "<iframe srcdoc=x>", "points": "![x](/etc/x.png)", "engine": "<b>e</b>"}
    text = study_markdown(doc, rows)
    assert "<iframe" not in text and "![" not in text and "<b>" not in text
    assert "**: ? point(s)" in text and "; ? s of wall time" in text and "&lt;b&gt;e" in text


def test_links_inside_a_results_folder_to_files_outside_the_root_are_not_read(
    tmp_path: Path,
) -> None:
    """study.json, results.csv or a plot that is a link to a file outside the Studies root is
    refused with the file named; a link that stays inside the root is read."""
    root, elsewhere = tmp_path / "root", tmp_path / "elsewhere"
    root.mkdir()
    elsewhere.mkdir()
    outside = _results(elsewhere)
    for name in ("study.json", "results.csv"):
        (root / name.replace(".", "_")).mkdir()
        out = _results(root / name.replace(".", "_"))
        (out / name).unlink()
        (out / name).symlink_to(outside / name)
        view, said = _view(root)
        assert not view.open_folder(str(out))
        assert said[-1][0] == "Study not opened"
        assert f"{out}: {name} leads to {outside / name}, outside {root}" in said[-1][1]
    (root / "plot").mkdir()
    out = _results(root / "plot")
    first = read_results(out)[0]["plots"][0]
    (out / first).unlink()
    (out / first).symlink_to(outside / first)
    view, said = _view(root)
    assert view.open_folder(str(out))
    assert said[-1][0] == "Study opened, its plot not shown" and "outside" in said[-1][1]
    assert view.image.visible is False
    # Inside the root a link is followed: the same plot linked from a sibling folder shows.
    (out / first).unlink()
    (out / first).symlink_to(root / "study_json" / "out" / first)
    assert view.open_folder(str(out)) and said[-1][0] == "Study opened" and view.image.visible


def test_a_plot_of_too_many_pixels_is_refused_before_it_is_decoded(tmp_path: Path) -> None:
    """A small PNG that claims 12,000 x 12,000 px is refused from its header, quickly."""
    import time

    from PIL import Image

    out = _results(tmp_path)
    first = read_results(out)[0]["plots"][0]
    Image.new("1", (12_000, 12_000)).save(out / first)  # 1 bit per pixel: a small file
    assert (out / first).stat().st_size < 1 << 20
    view, said = _view(tmp_path)
    t0 = time.perf_counter()
    assert view.open_folder(str(out))
    assert time.perf_counter() - t0 < 2.0
    assert said[-1][0] == "Study opened, its plot not shown"
    assert "12000 x 12000 px is larger than the 25,000,000 px" in said[-1][1]


@pytest.mark.parametrize(
    "text", ["x" * 5_000, "out\0/x", "~nosuchuser_afp/x", "a/" + "b" * 300 + "/c"]
)
def test_a_path_that_cannot_be_a_folder_gets_a_message_at_once(tmp_path: Path, text: str) -> None:
    """A path far too long, with a NUL, through an unknown user's home or with a name longer than
    the file system allows: one 'Study not opened' message, no exception."""
    view, said = _view(tmp_path)
    assert not view.open_folder(text)
    assert len(said) == 1 and said[0][0] == "Study not opened"
