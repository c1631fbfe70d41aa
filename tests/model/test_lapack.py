"""twin/model/lapack.py gives numpy.linalg's answers (to rounding) and its errors on singular input."""

from __future__ import annotations

import numpy as np
import pytest

from twin.model import lapack


@pytest.mark.parametrize("n", [1, 3, 6, 12])
def test_solve_and_inv_match_numpy(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(50):
        A = rng.normal(size=(n, n)) + n * np.eye(n)
        b = rng.normal(size=n)
        B = rng.normal(size=(n, 4))
        np.testing.assert_allclose(lapack.solve(A, b), np.linalg.solve(A, b), rtol=1e-12)
        np.testing.assert_allclose(lapack.solve(A, B), np.linalg.solve(A, B), rtol=1e-12)
        np.testing.assert_allclose(lapack.inv(A), np.linalg.inv(A), rtol=1e-12, atol=1e-14)


def test_solve_takes_c_ordered_rows_of_a_bigger_array() -> None:
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 6)) + 6 * np.eye(6)
    b = rng.normal(size=(6, 6))[:, 2]  # a strided column
    np.testing.assert_allclose(lapack.solve(A.T, b), np.linalg.solve(A.T, b), rtol=1e-12)


@pytest.mark.parametrize("shape", [(3, 3), (6, 6), (3, 5)])
def test_svd_is_numpys_full_svd(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(shape[1])
    for _ in range(50):
        A = rng.normal(size=shape)
        U, s, Vt = lapack.svd(A)
        U0, s0, Vt0 = np.linalg.svd(A)
        assert U.shape == U0.shape and s.shape == s0.shape and Vt.shape == Vt0.shape
        np.testing.assert_allclose(s, s0, rtol=1e-12)
        np.testing.assert_allclose((U[:, : len(s)] * s) @ Vt[: len(s)], A, atol=1e-12)


def test_singular_matrices_raise_numpys_error() -> None:
    A = np.array([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(np.linalg.LinAlgError):
        lapack.solve(A, np.ones(2))
    with pytest.raises(np.linalg.LinAlgError):
        lapack.inv(A)


def test_the_answers_are_scipys_lapack_bindings_bit_for_bit() -> None:
    """The ufuncs numpy calls give the very numbers of scipy's gesv and gesdd bindings."""
    from scipy.linalg import lapack as sl

    rng = np.random.default_rng(7)
    for n in (3, 6):
        for _ in range(200):
            A = rng.normal(size=(n, n))
            b = rng.normal(size=n)
            np.testing.assert_array_equal(lapack.solve(A, b), sl.dgesv(A, b)[2])
            u, s, vt, _ = sl.dgesdd(A, compute_uv=1, full_matrices=1)
            for got, ref in zip(lapack.svd(A), (u, s, vt), strict=True):
                np.testing.assert_array_equal(got, ref)


def test_a_singular_matrix_prints_no_warning_before_the_error() -> None:
    """In a fresh interpreter (pytest resets warning filters per test), a singular solve, inverse
    and SVD raise LinAlgError with nothing printed before: numpy's RuntimeWarning of the
    NaN-filled result is filtered for these calls."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from twin.model import lapack\n"
        "A = np.array([[1.0, 2.0], [2.0, 4.0]])\n"
        "for f in (lambda: lapack.solve(A, np.ones(2)), lambda: lapack.solve(A, np.ones((2, 3))),\n"
        "          lambda: lapack.inv(A), lambda: lapack.svd(np.full((3, 3), np.nan))):\n"
        "    try:\n"
        "        f()\n"
        "    except np.linalg.LinAlgError:\n"
        "        print('raised')\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.split() == ["raised"] * 4, p.stdout + p.stderr
    assert p.stderr == ""
