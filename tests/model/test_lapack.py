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
