"""Exact ergodic rate of a Rician channel, and the paper's Monte Carlo check.

With ``h~ = sqrt(K/(1+K)) + sqrt(1/(1+K)) g``, g ~ CN(0, 1), the fading power |h~|^2 is a
Poisson(K) mixture of Gamma(k+1, 1/(1+K)) variables (``2(1+K)|h~|^2 ~ ncx2(2, 2K)``).  The
ergodic rate at average SNR ``snr`` is then (Alouini & Goldsmith 1997, docs/MODEL.md §2)::

    R = log2(e) * sum_{j>=1} e^b E_j(b) * P[Poisson(K) >= j-1],   b = (1+K)/snr,

with E_j the generalised exponential integral.  ``e^b E_j(b)`` is evaluated directly — by
``scipy.special.expn`` for b <= 1 and by its continued fraction for b > 1 — so there is no
overflow of e^b at low SNR.  The series is truncated where the Poisson tail is below 1e-17.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import special

__all__ = ["ergodic_rate", "ergodic_rate_mc", "scaled_expn"]

LOG2_E = 1.0 / np.log(2.0)
_TAIL = 1e-17
_FEW = 4         # up to this many points, one at a time in floats (about 50x faster than the arrays for one)


def _scaled_expn_direct(n: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``exp(x) * E_n(x)`` element-wise for 1-D integer ``n`` >= 1 and x > 0."""
    out = np.empty(x.shape)
    small = x <= 1.0
    if np.any(small):
        out[small] = special.expn(n[small], x[small]) * np.exp(x[small])
    big = ~small
    if np.any(big):
        # Modified Lentz evaluation of the continued fraction of E_n (Numerical Recipes
        # 6.3), which yields exp(x)*E_n(x) without forming exp(x).
        nb, xb = n[big].astype(float), x[big]
        b = xb + nb
        c = np.full(b.shape, 1e300)
        d = 1.0 / b
        h = d.copy()
        for i in range(1, 500):
            an = -i * (nb - 1.0 + i)
            b = b + 2.0
            d = 1.0 / (an * d + b)
            c = b + an / c
            delta = c * d
            h *= delta
            if np.all(np.abs(delta - 1.0) < 1e-16):
                break
        out[big] = h
    return out


def _scaled_expn_one(max_order: int, x: float) -> list[float]:
    """:func:`scaled_expn` of one x in plain floats: the same evaluation and recurrences without the array
    machinery, whose per-order cost dominates for the few points ``uavplan fly`` evaluates per sample."""
    if not math.isfinite(x):                 # b = (1+K)/snr of a subnormal snr: exp(x) E_n(x) ~ 1/(x+n) -> 0
        return [0.0] * max_order
    m = min(max(int(x), 1), max_order)
    if x <= 1.0:
        ym = float(special.expn(m, x)) * float(np.exp(x))
    else:                                    # the same modified Lentz continued fraction as above
        b = x + m
        c, d = 1e300, 1.0 / b
        ym = d
        for i in range(1, 500):
            an = -i * (m - 1.0 + i)
            b += 2.0
            d = 1.0 / (an * d + b)
            c = b + an / c
            delta = c * d
            ym *= delta
            if abs(delta - 1.0) < 1e-16:
                break
    y = [0.0] * max_order
    y[m - 1] = ym
    for n in range(m, max_order):            # y_{n+1} = (1 - x*y_n)/n
        y[n] = (1.0 - x * y[n - 1]) / n
    for n in range(m - 1, 0, -1):            # y_n = (1 - n*y_{n+1})/x
        y[n - 1] = (1.0 - n * y[n]) / x
    return y


def scaled_expn(max_order: int, x: np.ndarray) -> np.ndarray:
    """``exp(x) * E_n(x)`` for n = 1..max_order and every x > 0: shape ``x.shape + (max_order,)``.

    One direct evaluation per x at the order m = clip(floor(x), 1, max_order), then the
    recurrence ``y_{n+1} = (1 - x*y_n)/n`` upwards (stable for n >= x) and
    ``y_n = (1 - n*y_{n+1})/x`` downwards (stable for n < x).
    """
    x = np.asarray(x, dtype=float)
    flat = x.ravel()
    if flat.size <= _FEW:
        rows_one = [_scaled_expn_one(max_order, float(v)) for v in flat]
        return np.array(rows_one, dtype=float).reshape(x.shape + (max_order,))
    start = np.clip(np.floor(flat), 1, max_order).astype(int)
    y = np.empty((flat.size, max_order))
    rows = np.arange(flat.size)
    y[rows, start - 1] = _scaled_expn_direct(start, flat)
    for n in range(1, max_order):  # fill column n (order n+1) from column n-1
        up = start <= n
        if np.any(up):
            y[up, n] = (1.0 - flat[up] * y[up, n - 1]) / n
    for n in range(max_order - 1, 0, -1):  # fill column n-1 (order n) from column n
        down = start > n
        if np.any(down):
            y[down, n - 1] = (1.0 - n * y[down, n]) / flat[down]
    return y.reshape(x.shape + (max_order,))


@functools.lru_cache(maxsize=64)
def _poisson_tail(k: float) -> np.ndarray:
    """The series' weights P[Poisson(K) >= j-1], j = 1, 2, ..., to where they fall below 1e-17 (read-only)."""
    if k > 0:
        j = np.arange(1, int(k + 15.0 * np.sqrt(k) + 50) + 1)
        # P[Poisson(K) >= j-1] = P[Poisson(K) > j-2] (scipy.special.pdtrc, what scipy.stats.poisson.sf evaluates),
        # decreasing in j; 1 for j = 1
        weight = np.where(j >= 2, special.pdtrc(np.maximum(j - 2, 0), k), 1.0)
        weight = weight[: max(1, int(np.count_nonzero(weight >= _TAIL)))]
    else:
        weight = np.ones(1)
    weight.setflags(write=False)
    return weight


def ergodic_rate(snr, rician_k: float) -> np.ndarray:
    """Ergodic spectral efficiency E[log2(1 + snr*|h~|^2)] [bit/s/Hz], exact.

    Parameters
    ----------
    snr : array_like float — average SNR, linear (not dB); any shape
    rician_k : float — Rician K factor, linear, >= 0

    Returns
    -------
    ndarray float, same shape as ``snr`` — rate [bit/s/Hz]; 0 where snr <= 0.
    """
    snr = np.asarray(snr, dtype=float)
    k = float(rician_k)
    if k < 0 or not np.isfinite(k):
        raise ValueError(f"rician_k = {rician_k!r}: must be a finite number >= 0")
    weight = _poisson_tail(k)
    flat = snr.ravel()
    out = np.zeros(flat.shape)
    idx = np.flatnonzero(flat > 0)
    with np.errstate(over="ignore"):
        b = (1.0 + k) / flat[idx]
    keep = np.isfinite(b)         # an SNR so small that b overflows: the rate's limit, 0
    if np.any(keep):
        out[idx[keep]] = LOG2_E * (scaled_expn(weight.size, b[keep]) @ weight)
    return out.reshape(snr.shape)


def ergodic_rate_mc(snr, rician_k: float, *, rounds: int = 1000, rng=None) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo estimate of the ergodic rate (the paper's 1000 fading rounds).

    Returns ``(mean, standard_error)`` [bit/s/Hz], each of the shape of ``snr``.
    """
    rng = np.random.default_rng(rng)
    snr = np.asarray(snr, dtype=float)
    k = float(rician_k)
    g = (rng.standard_normal((rounds,) + snr.shape) + 1j * rng.standard_normal((rounds,) + snr.shape)) / np.sqrt(2.0)
    h = np.sqrt(k / (1 + k)) + np.sqrt(1 / (1 + k)) * g
    samples = np.log2(1.0 + snr * np.abs(h) ** 2)
    return samples.mean(axis=0), samples.std(axis=0, ddof=1) / np.sqrt(rounds)
