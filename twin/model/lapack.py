"""Small dense linear algebra for the per-sample hot paths, called straight into LAPACK.

numpy's ``np.linalg`` wraps each call in type and shape checks and an error-state context around
its generalised ufuncs: for a 6 x 6 system that wrapping costs about three times the arithmetic
(9 us against 2.4 us measured on the AMD machine of docs/benchmarks.md). A control sample solves or
decomposes about twenty such matrices (the 6-RSS Newton steps, the task Jacobians, the damped
inverses, the rigid fits, the Kalman gains), so these functions call numpy's LAPACK ufuncs
(``numpy.linalg._umath_linalg``: ``gesv`` for solve and inverse, ``gesdd`` for the SVD) without
the wrapping. Same routines, same answers (bit for bit, checked against scipy's bindings of the
same drivers); the arguments must already be float64 arrays of the right shape (these are
internal helpers, not user-facing input checks).

Those ufuncs are numpy's private module. Where a numpy lacks them (or names them otherwise),
scipy's thin LAPACK bindings serve instead, imported at the first call: ``scipy.linalg`` takes
longer to import than numpy and pybullet together, so a run does not load it for this.

On a singular matrix the ufuncs fill their output with NaN; these functions then raise numpy's
``LinAlgError``, as ``np.linalg`` does, and the RuntimeWarning numpy would print first is
filtered for these calls only.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["solve", "inv", "svd"]

Mat = NDArray[np.float64]
_EYE: dict[int, Mat] = {}

try:
    from numpy.linalg import _umath_linalg as _ufuncs

    _SOLVE1: Callable[..., Any] | None = _ufuncs.solve1
    _SOLVE: Callable[..., Any] | None = _ufuncs.solve
    _INV: Callable[..., Any] | None = _ufuncs.inv
    _SVD_F: Callable[..., Any] | None = _ufuncs.svd_f
except (ImportError, AttributeError):  # pragma: no cover - another numpy layout
    _SOLVE1 = _SOLVE = _INV = _SVD_F = None
else:
    warnings.filterwarnings(
        "ignore",
        message=r"invalid value encountered in (solve1|solve|inv|svd_f)$",
        category=RuntimeWarning,
    )

_drivers: dict[str, Callable[..., Any]] = {}


def _driver(name: str) -> Callable[..., Any]:  # pragma: no cover - numpy without the ufuncs
    """scipy's binding of a LAPACK routine, imported at the first call."""
    f = _drivers.get(name)
    if f is None:
        from scipy.linalg import lapack

        f = _drivers[name] = getattr(lapack, name)
    return f


def solve(A: Mat, b: Mat) -> Mat:
    """x with A x = b for a square A (n, n) and b (n,) or (n, k); raises numpy's ``LinAlgError``
    when A is singular, as ``np.linalg.solve`` does."""
    if _SOLVE1 is not None and _SOLVE is not None:
        x: Mat = _SOLVE1(A, b) if b.ndim == 1 else _SOLVE(A, b)
        if x.flat[0] != x.flat[0]:  # NaN: LAPACK found A singular
            raise np.linalg.LinAlgError("Singular matrix")
        return x
    _, _, x, info = _driver("dgesv")(A, b)  # pragma: no cover
    if info != 0:  # pragma: no cover
        raise np.linalg.LinAlgError("Singular matrix")
    return x  # pragma: no cover


def inv(A: Mat) -> Mat:
    """The inverse of a square A (n, n), by the same LU solve against the identity as
    ``np.linalg.inv``; raises ``LinAlgError`` when A is singular."""
    if _INV is not None:
        out: Mat = _INV(A)
        if out.flat[0] != out.flat[0]:
            raise np.linalg.LinAlgError("Singular matrix")
        return out
    n = A.shape[0]  # pragma: no cover
    eye = _EYE.get(n)  # pragma: no cover
    if eye is None:  # pragma: no cover
        eye = _EYE[n] = np.eye(n)
    return solve(A, eye)  # pragma: no cover


def svd(A: Mat) -> tuple[Mat, Mat, Mat]:
    """U, s, Vt of a matrix A (m, n) with A = U diag(s) Vt, s descending (``np.linalg.svd`` with
    full matrices); raises ``LinAlgError`` when the decomposition does not converge."""
    if _SVD_F is not None:
        u, s, vt = _SVD_F(A)
        if s.flat[0] != s.flat[0]:
            raise np.linalg.LinAlgError("SVD did not converge")
        return u, s, vt
    u, s, vt, info = _driver("dgesdd")(A, compute_uv=1, full_matrices=1)  # pragma: no cover
    if info != 0:  # pragma: no cover
        raise np.linalg.LinAlgError("SVD did not converge")
    return u, s, vt  # pragma: no cover
