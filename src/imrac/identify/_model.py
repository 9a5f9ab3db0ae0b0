"""All-pole joint models ``b / (a1 s^n + ... + an+1)`` and a parameterisation that is stable
by construction.

The transfer function fixes the coefficients only up to a common factor: ``(c b) / (c a(s))`` is
the same model for any ``c > 0``.  The papers remove the factor by fixing ``a1 = 0.001``; we
estimate the monic form (``a1 = 1``) and rescale at the end (``fix_a1``), or, with ``a1``
"free", report the form whose constant term is 1 (then ``b`` is the static gain).

For the searches the monic denominator is a product of first- and second-order factors with
positive coefficients, each coefficient the exponential of a parameter:
``(s + e^p0)(s^2 + e^p1 s + e^p2)...``.  Every such product is stable, and every stable
all-pole model has one, so the optimisers search exactly the stable models.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._data import IdentificationError

FloatArray = NDArray[np.float64]

__all__ = ["MAX_ORDER", "ModelStructure"]

MAX_ORDER = 5


@dataclass(frozen=True)
class ModelStructure:
    """``b / (a1 s^n + a2 s^(n-1) + ... + a_{n+1})``.

    Parameters
    ----------
    order : int
        ``n``, 1 to 5 (the papers' joints: 3).
    fix_a1 : float or None
        Value the leading coefficient is reported with (the papers: 0.001).  ``None``: ``a1``
        is estimated with the constant term ``a_{n+1} = 1`` as the scale.
    """

    order: int = 3
    fix_a1: float | None = 0.001

    def __post_init__(self) -> None:
        if not (isinstance(self.order, int) and 1 <= self.order <= MAX_ORDER):
            raise IdentificationError(f"order must be 1..{MAX_ORDER}, got {self.order!r}")
        if self.fix_a1 is not None and not (np.isfinite(self.fix_a1) and self.fix_a1 > 0):
            raise IdentificationError(f"fix_a1 must be a positive number, got {self.fix_a1!r}")

    @property
    def n_params(self) -> int:
        """Search parameters: ``order`` for the denominator, one for the gain."""
        return self.order + 1

    def scale(self, b: float, monic: FloatArray) -> tuple[float, FloatArray]:
        """Reported ``(b, a)`` for the monic model ``b / monic(s)``."""
        c = self.fix_a1 if self.fix_a1 is not None else 1.0 / float(monic[-1])
        return float(b) * c, np.asarray(monic, dtype=float) * c


def coefficients(params: ArrayLike, order: int) -> tuple[FloatArray, FloatArray]:
    """``(b, monic_den)`` for a batch of parameter vectors.

    Parameters
    ----------
    params : array_like (N, order + 1) or (order + 1,)
        Log-coefficients of the factors, then the log of the gain.
    order : int

    Returns
    -------
    b : ndarray (N,)
    den : ndarray (N, order + 1), highest power first, leading 1.

    Examples
    --------
    >>> b, den = coefficients(np.log([2.0, 3.0, 4.0, 5.0]), 3)   # (s+2)(s^2+3s+4), b = 5
    >>> den[0].tolist(), round(float(b[0]), 12)
    ([1.0, 5.0, 10.0, 8.0], 5.0)
    """
    p = np.atleast_2d(np.asarray(params, dtype=float))
    if p.shape[1] != order + 1:
        raise IdentificationError(f"{order + 1} parameters expected, got {p.shape[1]}")
    e = np.exp(p)
    N = p.shape[0]
    den = np.ones((N, 1))
    i = 0
    if order % 2 == 1:
        den = np.stack([np.ones(N), e[:, 0]], axis=1)
        i = 1
    while i < order:
        quad = np.stack([np.ones(N), e[:, i], e[:, i + 1]], axis=1)
        den = np.stack([np.convolve(d, q) for d, q in zip(den, quad, strict=True)])
        i += 2
    return e[:, order], den


def to_params(b: float, monic: ArrayLike) -> FloatArray:
    """Parameters of the nearest stable model to ``b / monic(s)``.

    Roots in the right half-plane are reflected into the left one (the same magnitude response),
    real roots are paired into quadratics, a leftover real root is the first-order factor.
    """
    den = np.asarray(monic, dtype=float)
    order = den.size - 1
    roots = np.roots(den)
    roots = np.where(roots.real > 0, -roots.conj(), roots)
    roots = np.where(np.abs(roots.real) < 1e-9, roots - 1e-6, roots)  # keep strictly stable
    complex_ = sorted((r for r in roots if r.imag > 1e-12), key=lambda r: abs(r))
    real = sorted(float(-r.real) for r in roots if abs(r.imag) <= 1e-12)
    params: list[float] = []
    if order % 2 == 1:
        params.append(np.log(real.pop(0)))
    quads: list[tuple[float, float]] = [
        (2.0 * float(-r.real), float(abs(r) ** 2)) for r in complex_
    ]
    while len(real) >= 2:
        p, q = real.pop(0), real.pop(0)
        quads.append((p + q, p * q))
    for c1, c0 in quads:
        params += [np.log(c1), np.log(c0)]
    if not np.isfinite(b) or b <= 0:
        b = abs(b) if np.isfinite(b) and b != 0 else 1.0
    params.append(np.log(b))
    return np.asarray(params)


def from_monic(b: float, monic: ArrayLike) -> tuple[float, FloatArray]:
    """Normalise ``b / den(s)`` to a monic denominator."""
    den = np.asarray(monic, dtype=float)
    return float(b) / float(den[0]), den / den[0]
