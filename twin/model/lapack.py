"""Small dense linear algebra for the per-sample hot paths, called straight into LAPACK.

numpy's ``np.linalg`` wraps each call in type and shape checks and a generalised-ufunc dispatch:
for a 6 x 6 system that wrapping costs about seven times the arithmetic (14 us against 2 us on the
2 GHz Xeon of the README's benchmarks). A control sample solves or decomposes about twenty such
matrices (the 6-RSS Newton steps, the task Jacobians, the damped inverses, the rigid fits, the
Kalman gains), so these functions call the LAPACK drivers numpy itself uses (``gesv`` for solve and
inverse, ``gesdd`` for the SVD) through scipy's thin bindings. Same routines, same answers; the
arguments must already be float64 arrays of the right shape (these are internal helpers, not
user-facing input checks).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["solve", "inv", "svd"]

Mat = NDArray[np.float64]
_EYE: dict[int, Mat] = {}
_drivers: dict[str, Callable[..., Any]] = {}


def _driver(name: str) -> Callable[..., Any]:
    """scipy's binding of a LAPACK routine, imported at the first call (scipy.linalg takes a
    tenth of a second to import; modules that only import this one do not pay it)."""
    f = _drivers.get(name)
    if f is None:
        from scipy.linalg import lapack

        f = _drivers[name] = getattr(lapack, name)
    return f


def solve(A: Mat, b: Mat) -> Mat:
    """x with A x = b for a square A (n, n) and b (n,) or (n, k); raises numpy's ``LinAlgError``
    when A is singular, as ``np.linalg.solve`` does."""
    _, _, x, info = _driver("dgesv")(A, b)
    if info != 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return x


def inv(A: Mat) -> Mat:
    """The inverse of a square A (n, n), by the same LU solve against the identity as
    ``np.linalg.inv``; raises ``LinAlgError`` when A is singular."""
    n = A.shape[0]
    eye = _EYE.get(n)
    if eye is None:
        eye = _EYE[n] = np.eye(n)
    return solve(A, eye)


def svd(A: Mat) -> tuple[Mat, Mat, Mat]:
    """U, s, Vt of a matrix A (m, n) with A = U diag(s) Vt, s descending (``np.linalg.svd`` with
    full matrices); raises ``LinAlgError`` when the decomposition does not converge."""
    u, s, vt, info = _driver("dgesdd")(A, compute_uv=1, full_matrices=1)
    if info != 0:
        raise np.linalg.LinAlgError("SVD did not converge")
    return u, s, vt
