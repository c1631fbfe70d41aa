"""The laid-tow view follows the samples it is fed: each course of a ply afresh, and while
running at most ``LAID_EVERY`` samples behind whatever the sample count is when the scene asks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from twin.model.tow import TowSpec
from twin.run.phases import COURSE
from twin.web.laid_tow import LAID_EVERY, LaidTowView

TOW = TowSpec()


def _samples(n: int, x0_m: float) -> list:  # type: ignore[type-arg]
    """n course samples of a head moving along x from x0_m (no mandrel: the path only)."""
    out = []
    for k in range(n):
        p = np.array([x0_m + 1e-3 * k, 0.0, 0.0, 0.0, 0.0, 0.0])
        out.append(SimpleNamespace(phase=COURSE, p_rs_true=p, p_rs_d=p))
    return out


def test_a_second_course_as_long_as_the_first_is_shown_at_its_end() -> None:
    """The next course of a ply, with as many samples as the one before, replaces its path."""
    view = LaidTowView()
    view.start_course(None)
    view.update(_samples(30, 0.0), "pblf", True, [], TOW, force=True)
    assert view.laid is not None and view.laid.points_ref[0, 0] == 0.0
    view.start_course(None)
    view.update(_samples(30, 1.0), "pblf", False, [], TOW)
    assert view.laid is not None and view.laid.points_ref[0, 0] == 1.0


def test_while_running_the_path_is_never_more_than_laid_every_samples_behind() -> None:
    """Whatever counts the scene happens to see (none a multiple of LAID_EVERY), the path keeps up."""
    view = LaidTowView()
    view.start_course(None)
    s = _samples(200, 0.0)
    for n in range(3, 200, 7):
        view.update(s[:n], "pblf", True, [], TOW)
        assert view.laid is not None
        assert n - len(view.laid.points_ref) < LAID_EVERY, n
