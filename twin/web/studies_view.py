"""The page's Studies folder: open a study's results folder and look at its plots and numbers.

A study runs from the command line (``python app.py --study FILE.toml --out DIR``, design.md
§15); here the user names DIR, and the folder shows what the study holds (points, runs, failures,
where it ran), each method's mean and worst course RMSE of the position, and any of its plots.
Only the files the study itself lists are read: study.json, results.csv and the PNGs named in
study.json, each as an untrusted file (``twin.files``): a regular file, inside the Studies root
with every link followed, within its size cap; a plot's pixels are counted from its header before
it is decoded. Every value read from the folder is data, shown as text or as a number after
parsing, never as markup. Nothing here touches the simulation. User text in the folder's markdown goes through
``plain``; notifications are plain text already (the panel makes them one line), so their text
is given as it is.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from twin.control.registry import METHODS
from twin.files import UntrustedFileError, read_bytes
from twin.study.plots import position_rmse
from twin.study.results import read_results
from twin.web.plain_text import one_line, plain

__all__ = ["StudiesView", "study_markdown", "plot_label"]

_EMPTY = (
    "No study open. Run one from a terminal, e.g. "
    "`python app.py --study examples/robustness_study.toml --out study_out`, then give its "
    "folder here ({root})."
)
_NO_PLOT = "(no plot)"
_PATH_MAX_CHARS = 1024
PLOT_CAP_BYTES = 32 << 20
"""The largest plot file opened."""
PLOT_CAP_PIXELS = 25_000_000
"""The most pixels a plot may have (a study draws about 1 M); checked before decoding."""
_PLOT_NAME = re.compile(r"^[A-Za-z0-9_.\-]+\.png$")

Notify = Callable[[Any, str, str, bool], None]
"""notify(client, title, body, error)."""


def plot_label(name: str) -> str:
    """What a study's plot shows, short enough for the Plot dropdown."""
    m = re.fullmatch(r"metrics_(.+)\.png", name)
    if m:
        return f"all metrics vs {m[1]}"
    m = re.fullmatch(r"map_(.+?)__(.+)\.png", name)
    if m:
        return f"map {m[1]} x {m[2]}"
    return name


def _count(v: Any) -> str:
    """A count read from study.json, as digits; '?' for anything else (it is data, never text
    put into the page)."""
    return str(v) if isinstance(v, int) and not isinstance(v, bool) else "?"


def _seconds(v: Any) -> str:
    """A duration read from study.json, as a number; '?' for anything else."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return "?"
    return f"{v:.6g}"


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def study_markdown(doc: dict[str, Any], rows: list[dict[str, str]]) -> str:
    """What the study holds, and each method's course RMSE of the position (the mean of its x, y
    and z RMSEs; mean over the finished runs and the worst point), as markdown. Every value read
    from the folder is data: counts and times are shown as numbers after parsing (anything else
    as '?'), text goes through ``plain``."""
    swept = ", ".join(plain(str(s), 60) for s in doc.get("swept", [])) or "nothing"
    lines = [
        f"**{plain(Path(str(doc.get('study_file', '?'))).name, 80)}**: "
        f"{_count(doc.get('points'))} point(s), {_count(doc.get('runs'))} run(s), "
        f"{_count(doc.get('finished'))} finished, {_count(doc.get('failed'))} failed; "
        f"swept: {swept}.",
        f"Ran on: {plain(str(doc.get('engine', '?')), 120)}; {_seconds(doc.get('wall_s'))} s of "
        "wall time"
        + (
            " (interrupted: run the same command again to finish)."
            if doc.get("interrupted") is True
            else "."
        ),
    ]
    finished = doc.get("finished")
    if isinstance(finished, int) and finished != len(rows):
        lines.append(
            f"**results.csv holds {len(rows)} row(s), study.json counts {finished} finished "
            "run(s)**: the folder is incomplete or was edited; run the study again with --out on "
            "this folder to rewrite it."
        )
    lines += [
        "",
        "Course RMSE of the position, the mean of its x, y and z RMSEs (as the study's plots "
        "draw it; not the RMSE of the 3D distance), per run:",
        "",
        "| method | runs ok | mean over runs [mm] | worst run [mm] | at point |",
        "| --- | --- | --- | --- | --- |",
    ]
    swept_names = [str(k) for k in doc.get("swept", [])]
    seeds = doc.get("seeds")
    several_seeds = isinstance(seeds, list) and len(seeds) > 1

    def where(r: dict[str, str]) -> str:
        """The point's id with its swept values (and the seed when there are several)."""
        vals = [f"{k} {r[k]}" for k in swept_names if k in r]
        if several_seeds and "seed" in r:
            vals.append(f"seed {r['seed']}")  # made plain with the rest below
        return plain(str(r.get("point", "?")), 12) + (
            f" ({plain(', '.join(vals), 120)})" if vals else ""
        )

    methods = list(dict.fromkeys(r.get("method", "") for r in rows))
    for m in methods:
        ok = [r for r in rows if r.get("method") == m and r.get("status") == "ok"]
        vals = []
        for r in ok:
            v = position_rmse({k: _float(x) for k, x in r.items() if k.startswith("rmse_")})
            if math.isfinite(v):
                vals.append((v, where(r)))
        label = METHODS[m].label if m in METHODS else plain(m, 40)
        if vals:
            worst = max(vals)
            mean = float(np.mean([v for v, _ in vals]))
            lines.append(f"| {label} | {len(ok)} | {mean:#.3g} | {worst[0]:#.3g} | {worst[1]} |")
        else:
            lines.append(f"| {label} | 0 | - | - | - |")
    return "\n".join(lines)


class StudiesView:
    """The folder's widgets and what they do (built inside the panel's Studies folder)."""

    def __init__(
        self,
        gui: Any,
        notify: Notify,
        notify_others: Notify | None = None,
        root: Path | None = None,
    ) -> None:
        """notify_others(client, ...): tell every page but that client (the view is shared);
        root: the folder whose results folders may be opened (app.py's ``--studies-root``; by
        default the working folder). Nothing outside it is opened, or even looked at."""
        self._notify = notify
        self._notify_others = notify_others
        self.root = (root or Path.cwd()).expanduser().resolve()
        self._folder: Path | None = None
        self._plot_files: dict[str, str] = {}  # dropdown label -> file name
        where = f"under {one_line(str(self.root), 120)} on the machine serving this page"
        self.path = gui.add_text(
            "Results folder",
            "",
            hint=f"a study's --out folder, {where} (a relative path starts there); then click "
            "Open the study (Enter does not open it)",
        )
        self.open = gui.add_button("Open the study")
        self.summary = gui.add_markdown(_EMPTY.format(root=plain(where, 200)))
        self.plot = gui.add_dropdown("Plot", (_NO_PLOT,), initial_value=_NO_PLOT)
        self.image = gui.add_image(np.zeros((2, 2, 3), np.uint8), format="png", visible=False)
        self.enlarge = gui.add_markdown(
            "The plot is drawn to the panel's width: hover it and click the expand icon at its "
            "lower right to see it full size (the PNG itself is in the results folder).",
            visible=False,
        )

        @self.open.on_click
        def _(event: Any) -> None:
            self.open_folder(str(self.path.value), event.client)

        @self.plot.on_update
        def _(event: Any) -> None:
            label = str(self.plot.value)
            self.show_plot(self._plot_files.get(label, label), getattr(event, "client", None))

    def _image_shown(self, shown: bool) -> None:
        """Show or hide the plot with its hint on enlarging it."""
        self.image.visible = shown
        self.enlarge.visible = shown

    def _not_opened(self, client: Any, why: str) -> None:
        """The refusal's notification; the study open before stays and is named."""
        kept = f"; {one_line(str(self._folder), 120)} stays open" if self._folder else ""
        self._notify(client, "Study not opened", why + kept, True)

    def open_folder(self, text: str, client: Any = None) -> bool:
        """Open a results folder; a clear notification if it is not one (what was open stays)."""
        if not text.strip():
            self._not_opened(client, "give a results folder (a study's --out DIR)")
            return False
        if len(text) > _PATH_MAX_CHARS or "\0" in text:
            self._not_opened(
                client,
                f"{one_line(text.strip(), 80)} is not a folder name (longer than "
                f"{_PATH_MAX_CHARS} characters or holding a NUL); give the --out folder's path",
            )
            return False
        try:
            folder = (self.root / Path(text.strip()).expanduser()).resolve()
        except (OSError, RuntimeError, ValueError) as e:
            # ~nosuchuser, a loop of links, a name the system refuses
            self._not_opened(
                client,
                f"{one_line(text.strip(), 120)} cannot be followed to a folder "
                f"({one_line(str(e), 120)}); give the --out folder's path",
            )
            return False
        if not folder.is_relative_to(self.root):
            # Refused before any look at the path: the page learns nothing about what lies
            # outside the root (whether it exists, is a file, holds a study).
            self._not_opened(
                client,
                f"{one_line(text.strip(), 120)} is outside {one_line(str(self.root), 120)}, the "
                "folder this twin opens studies from; move the results there, or start the twin "
                "with --studies-root DIR",
            )
            return False
        problem = ""
        try:
            if folder.is_file():
                problem = f"is a file; give the folder that holds it ({one_line(str(folder.parent), 120)})"
            elif not folder.is_dir():
                problem = "does not exist on the machine serving this page"
        except OSError as e:  # a name too long for the file system, say
            problem = f"cannot be looked at ({one_line(e.strerror or str(e), 80)})"
        if problem:
            self._not_opened(client, f"{one_line(str(folder), 120)} {problem}")
            return False
        try:
            doc, rows = read_results(folder, self.root)
        except FileNotFoundError as e:
            name = Path(str(e.filename)).name if e.filename else "study.json"
            self._not_opened(
                client,
                f"{one_line(str(folder), 120)} has no {name}: give the --out folder of "
                "`python app.py --study FILE.toml --out DIR`",
            )
            return False
        except (OSError, ValueError) as e:
            self._not_opened(client, f"{one_line(str(folder), 120)}: {one_line(str(e), 400)}")
            return False
        plots = [p for p in doc.get("plots", []) if isinstance(p, str) and _PLOT_NAME.match(p)]
        self._folder = folder
        self.summary.content = f"Folder: {plain(str(folder), 160)}\n\n" + study_markdown(doc, rows)
        self._plot_files = {plot_label(p): p for p in plots}
        self.plot.options = tuple(self._plot_files) or (_NO_PLOT,)
        first = plots[0] if plots else _NO_PLOT
        self.plot.value = plot_label(first) if plots else _NO_PLOT
        trouble = self._show(first)
        opened = f"{len(rows)} result row(s), {len(plots)} plot(s)"
        if trouble:  # one notification: a second on the same subject would replace it
            self._notify(client, "Study opened, its plot not shown", f"{opened}; {trouble}", True)
        else:
            self._notify(client, "Study opened", opened, False)
        if self._notify_others is not None and client is not None:
            self._notify_others(
                client,
                "Study opened on another page",
                f"the Studies folder (shared by every page) now shows {one_line(str(folder), 120)}",
                False,
            )
        return True

    def show_plot(self, name: str, client: Any = None) -> None:
        """Show one of the open study's plots (hide the image for none); a notification if it
        cannot be shown."""
        trouble = self._show(name)
        if trouble:
            self._notify(client, "Study plot not shown", trouble, True)

    def _show(self, name: str) -> str:
        """Show the plot; '' when shown (or none asked), else why not."""
        if self._folder is None or name == _NO_PLOT or not _PLOT_NAME.match(name):
            self._image_shown(False)
            return ""
        from PIL import Image

        try:
            data = read_bytes(self._folder / name, PLOT_CAP_BYTES, root=self.root, name=name)
            with warnings.catch_warnings():  # the pixel count is checked here, below
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                im = Image.open(io.BytesIO(data))
            with im:
                w, h = im.size  # from the header: nothing is decoded yet
                if w * h > PLOT_CAP_PIXELS:
                    raise ValueError(
                        f"{w} x {h} px is larger than the {PLOT_CAP_PIXELS:,} px a study's "
                        "plot may have; open it from the results folder instead"
                    )
                arr = np.asarray(im.convert("RGB"))
        except FileNotFoundError:
            self._image_shown(False)
            return f"{one_line(name, 80)} is not in the folder (deleted or not written)"
        except UntrustedFileError as e:  # a link out of the root, a FIFO, too large
            self._image_shown(False)
            return one_line(str(e), 300)
        except (OSError, ValueError, Image.DecompressionBombError) as e:
            self._image_shown(False)
            return f"{one_line(name, 80)} cannot be read as an image: {one_line(str(e), 160)}"
        self.image.image = arr
        self._image_shown(True)
        return ""
