"""Polynomial roots (poles) of a batch of characteristic polynomials, and stability."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
BoolArray = NDArray[np.bool_]

__all__ = ["is_stable", "poles"]


def _as_poly_batch(den: ArrayLike, name: str = "den") -> tuple[FloatArray, bool]:
    """Coefficients as (N, n+1) float array, plus whether the input was a single polynomial."""
    p = np.asarray(den, dtype=np.float64)
    single = p.ndim == 1
    if single:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] == 0:
        raise ValueError(f"{name} must have shape (n+1,) or (N, n+1), got {np.shape(den)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} contains non-finite coefficients")
    if np.any(p[:, 0] == 0.0):
        # A batch shares one degree; a vanishing leading coefficient would silently put a
        # pole at infinity, so refuse instead of guessing.
        raise ValueError(f"{name} has a zero leading coefficient; strip it or fix the degree")
    return p, single


def companion(den: FloatArray) -> FloatArray:
    """Batched companion matrices (controllable canonical A) of monic-normalised ``den``.

    ``den`` (N, n+1) -> A (N, n, n) whose characteristic polynomial is ``den / den[:, 0]``;
    the one construction behind the poles, the closed-loop realisations and the Lyapunov test.
    """
    den = np.atleast_2d(den)
    n = den.shape[-1] - 1
    a = den[:, 1:] / den[:, :1]
    A = np.zeros((den.shape[0], n, n))
    if n > 1:
        A[:, np.arange(n - 1), np.arange(1, n)] = 1.0
    A[:, -1, :] = -a[:, ::-1]
    return A


def poles(den: ArrayLike) -> ComplexArray:
    """Roots of one or a batch of polynomials (highest power first).

    The roots are the eigenvalues of the companion matrices, computed for the whole
    batch in one ``np.linalg.eigvals`` call (LAPACK balances each matrix first, as
    ``np.roots`` does).

    Parameters
    ----------
    den : array_like, shape (n+1,) or (N, n+1)
        Real coefficients, highest power of ``s`` first; the leading coefficient must be
        non-zero.

    Returns
    -------
    ndarray of complex, shape (n,) or (N, n)
        Roots in rad/s sorted by real part, then imaginary part, ascending (numpy's
        complex ordering): the rightmost (dominant) pole is last.  For real coefficients
        LAPACK returns exact conjugate pairs, so a pair is ordered ``a - bj, a + bj``.

    Examples
    --------
    >>> poles([1.0, 3.0, 2.0]).tolist()
    [(-2+0j), (-1+0j)]
    """
    p, single = _as_poly_batch(den)
    n_batch, n1 = p.shape
    n = n1 - 1
    if n == 0:
        roots = np.empty((n_batch, 0), dtype=np.complex128)
    else:
        roots = np.sort(np.linalg.eigvals(companion(p)).astype(np.complex128), axis=-1)
    return roots[0] if single else roots


def is_stable(den: ArrayLike, *, margin: float = 0.0) -> BoolArray:
    """Whether every root of each polynomial has real part below ``-margin``.

    Parameters
    ----------
    den : array_like, shape (n+1,) or (N, n+1)
        Characteristic polynomial(s), highest power first.
    margin : float, optional
        Required stability margin in 1/s (default 0: asymptotic stability).  Roots on the
        imaginary axis are computed with rounding error, so a marginal polynomial may come
        out either way; use :func:`imrac.stability.routh_hurwitz` to classify those.

    Returns
    -------
    ndarray of bool, shape () or (N,)
        True where all roots satisfy ``Re(p) < -margin`` (a constant polynomial, which has
        no roots, counts as stable).

    Examples
    --------
    >>> is_stable([[1.0, 3.0, 2.0], [1.0, -1.0, 2.0]]).tolist()
    [True, False]
    """
    r = poles(den)
    return np.asarray(np.all(r.real < -float(margin), axis=-1), dtype=np.bool_)
