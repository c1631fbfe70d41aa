"""twin/control/delay_stability.py: the spectral radius taken block by block (strongly connected
components) is that of the whole matrix, for delay-line matrices and for every loop map the
latency-margin search builds; each built-in method's verdict is the one recorded."""

from __future__ import annotations

import numpy as np
import pytest

from twin.control import delay_stability as ds
from twin.control.gains import GAIN_PRESETS
from twin.model.timing import TIMING_PROFILES
from twin.run.loop_stability import method_stability
from twin.run.scenario import Scenario


def _whole(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize("seed", range(6))
def test_the_blocks_give_the_radius_of_the_whole_matrix(seed: int) -> None:
    """Random sparse maps with a delay line shifted by three (most states in one-state
    components), a self-loop or two, and a dense one: the same radius as all eigenvalues."""
    rng = np.random.default_rng(seed)
    n = 60
    M = np.zeros((n, n))
    for i in range(3, n):
        M[i, i - 3] = 1.0  # the line
    M[0, rng.integers(n - 3, n)] = rng.normal()  # its far end feeds back to its start
    for _ in range(20):
        M[rng.integers(n), rng.integers(n)] = rng.normal()
    M[rng.integers(n), :][:] = 0.0
    M[5, 5] = 1.7 if seed % 2 else 0.2  # a one-state component that may set the radius
    assert ds.spectral_radius(M) == pytest.approx(_whole(M), rel=1e-12, abs=1e-14)
    D = rng.normal(size=(12, 12))
    assert ds.spectral_radius(D) == pytest.approx(_whole(D), rel=1e-12)
    assert ds.spectral_radius(np.zeros((4, 4))) == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_the_components_are_scipys_strongly_connected_ones(seed: int) -> None:
    """On random sparse graphs (chains, cycles, self-loops) the components are those of scipy's
    csgraph, each state in exactly one."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(10 + seed)
    n = 80
    M = np.zeros((n, n))
    for _ in range(120):
        M[rng.integers(n), rng.integers(n)] = 1.0
    for i in range(1, 30):
        M[i, i - 1] = 1.0
    M[0, 29] = 1.0  # one long cycle
    comps = ds.strong_components(M)
    assert sorted(i for c in comps for i in c) == list(range(n))
    rows, cols = np.nonzero(M)
    _, label = connected_components(
        csr_array((np.ones(len(rows)), (rows, cols)), shape=(n, n)),
        directed=True,
        connection="strong",
    )
    ref = sorted(np.flatnonzero(label == c).tolist() for c in np.unique(label))
    assert sorted(comps) == ref


@pytest.mark.parametrize(
    ("sigma", "accel"), [(1e-4, 0.5), (3e-5, 2.0), (1e-3, 0.01), (0.01, 100.0), (1e-5, 1e-6)]
)
def test_the_closed_form_gains_solve_the_riccati_equation(sigma: float, accel: float) -> None:
    """The steady-state alpha-beta gains are those of scipy's discrete Riccati solution of the
    filter's model, over six decades of tracking index."""
    from scipy.linalg import solve_discrete_are

    dt = 0.03
    F = np.array([[1.0, dt], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = accel**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    R = np.array([[sigma**2]])
    P = solve_discrete_are(F.T, H.T, Q, R)
    K = (P @ H.T / float((H @ P @ H.T + R)[0, 0])).ravel()
    np.testing.assert_allclose(ds.FilterAxis(sigma, accel).gains(dt), K, rtol=1e-8)


def test_every_loop_map_of_the_margin_search_has_the_same_radius(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """PBLF-FF's whole search (latencies 0 to 1 s, six axes, up to 220 states) and PBLF's on the
    cell's timing: each map's block radius matches the whole matrix's to 1e-12."""
    diffs: list[float] = []
    blocks = ds.spectral_radius

    def both(M: np.ndarray) -> float:
        r = blocks(M)
        diffs.append(abs(r - _whole(M)))
        return r

    monkeypatch.setattr(ds, "spectral_radius", both)
    method_stability.cache_clear()
    try:
        for method in ("pblf_ff", "pblf"):
            method_stability(method, Scenario().gains, TIMING_PROFILES["cell"])
    finally:
        method_stability.cache_clear()
    assert len(diffs) > 600 and max(diffs) < 1e-12


RECORDED = {
    # method, preset, timing: stable, spectral radius, latency margin [ms]
    ("pblf", "sim", "ideal"): (True, 0.9416577007831031, 70),
    ("pblf", "sim", "cell"): (True, 0.9523013480891953, 50),
    ("pblf", "exp", "ideal"): (True, 0.9328682208294876, 50),
    ("pblf", "exp", "cell"): (True, 0.9733566557917186, 40),
    ("pblf_ff", "sim", "ideal"): (True, 0.9416577007831031, None),
    ("pblf_ff", "sim", "cell"): (True, 0.9420860697170896, None),
    ("pblf_ff", "exp", "ideal"): (True, 0.9328682208294876, None),
    ("pblf_ff", "exp", "cell"): (True, 0.9333831690575519, None),
    ("nonc", "sim", "ideal"): (True, 0.8045174189611337, 70),
    ("nonc", "sim", "cell"): (True, 0.9523013480891953, 50),
    ("nonc", "exp", "ideal"): (True, 0.8126449023505612, 50),
    ("nonc", "exp", "cell"): (True, 0.9733566557917186, 40),
    ("sots", "sim", "ideal"): (True, 0.8045174189611337, 50),
    ("sots", "sim", "cell"): (True, 0.978841300114012, 30),
    ("sots", "exp", "ideal"): (True, 0.8126449023505612, 50),
    ("sots", "exp", "cell"): (False, 1.0004291312561822, 20),
}
"""The verdicts of the delay check as it was when it branched on the method's key (commit
25c2073), before each method brought its own law: the same arithmetic gives the same numbers."""


@pytest.mark.parametrize(("method", "preset", "timing"), sorted(RECORDED))
def test_each_method_s_verdict_is_the_one_recorded(method: str, preset: str, timing: str) -> None:
    """Each built-in method, gain preset and timing profile: the verdict and the latency margin
    recorded, the radius to 1e-12."""
    r = method_stability(method, GAIN_PRESETS[preset], TIMING_PROFILES[timing])
    stable, radius, margin = RECORDED[method, preset, timing]
    assert (r.stable, r.latency_margin_ms) == (stable, margin)
    assert r.spectral_radius == pytest.approx(radius, rel=1e-12)
