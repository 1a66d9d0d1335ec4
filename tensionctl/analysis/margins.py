"""Stability margins of a SISO loop from its state-space model, by a dense frequency grid and
bisection refinement (python-control's SISO margin routines convert to transfer functions and
are fragile at high order, so every crossing is found here directly).

For a loop ``L`` (continuous, or discrete with sample time ``dt``):

* gain crossovers ω_c: ``|L(jω_c)| = 1``; phase margin at each ``180° - |∠L(jω_c)|`` (∠ in
  (-180°, 180°]): the phase change that would put the loop on -1;
* phase crossovers ω_p: ``∠L(jω_p) = -180°``; gain margin at each ``|20 log10 |L(jω_p)||``, the
  gain change, up or down, that would put the loop on -1 (a crossing with ``|L| > 1`` is a
  lower gain margin of a conditionally stable loop);
* delay margin: ``min PM_i / ω_ci`` (s);
* closed-loop stability of ``L / (1 + L)`` from its poles (margins of an unstable loop mean nothing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import control
import numpy as np

__all__ = ["Margins", "ResponseFn", "frequency_range", "grid_margins", "loop_margins", "response"]


@dataclass(frozen=True)
class Margins:
    """Margins of one loop.

    Attributes
    ----------
    gain_margin_db : float
        Smallest gain change (up or down) over the phase crossovers that reaches -1, dB (inf if
        the phase never reaches -180°).
    phase_margin_deg : float
        Smallest phase margin over the gain crossovers, degrees in [0, 180] (inf if |L| never
        crosses 1).  Meaningful only when ``stable``.
    delay_margin : float
        Smallest delay that destabilises, s (inf without gain crossovers).
    crossover : float
        Lowest gain-crossover frequency, rad/s (nan if none).
    gain_crossovers, phase_crossovers : ndarray
        All crossing frequencies found, rad/s.
    stable : bool
        Closed loop ``L/(1+L)`` stable.
    """

    gain_margin_db: float
    phase_margin_deg: float
    delay_margin: float
    crossover: float
    gain_crossovers: np.ndarray
    phase_crossovers: np.ndarray
    stable: bool


def response(L: control.StateSpace, w: np.ndarray) -> np.ndarray:
    """Complex frequency response of a SISO system at ``w`` (rad/s)."""
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    n = A.shape[0]
    z = np.exp(1j * w * L.dt) if L.isdtime(strict=True) else 1j * w
    if n == 0:
        return np.full(len(w), D[0, 0], dtype=complex)
    ev, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e10:  # diagonalisable: cheap for many frequencies
        Cb = (C @ V)[0]
        Bb = np.linalg.solve(V, B)[:, 0]
        return (Cb * Bb / (z[:, None] - ev[None, :])).sum(axis=1) + D[0, 0]
    out = np.empty(len(w), dtype=complex)
    for k, zk in enumerate(z):
        out[k] = (C @ np.linalg.solve(zk * np.eye(n) - A, B))[0, 0] + D[0, 0]
    return out


ResponseFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``fun(w, loop) -> L``: complex responses of loops ``loop`` (int, shape (K,)) at ``w`` (rad/s,
shape (K,)), shape (K,)."""

_TINY = np.finfo(float).tiny


def _bisect(f: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray, fa: np.ndarray,
            iters: int = 60) -> np.ndarray:
    """Sign changes of ``f`` in the brackets ``[a, b]`` (rad/s, shape (K,)), all at once, by
    bisection in log frequency to a relative width of 1e-12; ``fa = f(a)``."""
    a, b, fa = (np.array(v, dtype=float) for v in (a, b, fa))
    if a.size == 0:
        return a
    for _ in range(iters):
        m = np.sqrt(a * b)
        fm = f(m)
        same = (fm > 0) == (fa > 0)
        a, fa, b = np.where(same, m, a), np.where(same, fm, fa), np.where(same, b, m)
        if np.all(b / a - 1 < 1e-12):
            break
    return np.sqrt(a * b)


def frequency_range(mags: np.ndarray, dt: float | None, gains: Callable[[float], np.ndarray],
                    w_min: float | None = None, w_max: float | None = None) -> tuple[float, float]:
    """Grid limits (rad/s) for the crossing search of one or more loops.

    Parameters
    ----------
    mags : ndarray, shape (k,)
        Characteristic frequencies of the loops (pole and zero magnitudes, rad/s).
    dt : float or None
        Sample time, s (None: continuous).
    gains : callable
        ``gains(w) -> |L_i(w)|``, shape (m,), for a single frequency ``w`` (rad/s).
    w_min, w_max : float, optional
        Fixed limits.

    Returns
    -------
    lo, hi : float
        ``1e-4 ×`` the smallest magnitude to ``1e3 ×`` the largest (Nyquist for sampled loops);
        continuous loops go on up until every loop gain is below 1e-2, and down (each loop on its
        own, the lowest kept) while a loop gain below 1e2 is still rising towards low frequency.
    """
    mags = mags[(mags > 0) & np.isfinite(mags)]
    lo = w_min if w_min is not None else (1e-4 * mags.min() if mags.size else 1e-4)
    if w_max is not None:
        return lo, w_max
    if dt:
        return lo, math.pi / dt * (1 - 1e-9)
    hi = 1e3 * mags.max() if mags.size else 1e4  # past every pole and zero, until the gain has fallen
    while np.max(gains(hi)) > 1e-2 and hi < 1e12:
        hi *= 10.0
    lows = []
    for i in range(len(gains(lo))):
        x = lo
        while 0 < gains(x)[i] < 1e2 and x > 1e-12:
            if gains(x / 10)[i] <= gains(x)[i]:
                break  # gain not rising towards low frequency: no integrator to chase
            x /= 10.0
        lows.append(x)
    return min(lows, default=lo), hi


def grid_margins(fun: ResponseFn, w: np.ndarray, H: np.ndarray, stable: bool | Sequence[bool],
                 phase_valid: np.ndarray | None = None) -> list[Margins]:
    """Margins of ``m`` loops from their responses on a grid, every crossing refined by bisection.

    Parameters
    ----------
    fun : ResponseFn
        Response of loop ``i`` at any frequency (the refinement).
    w : ndarray, shape (F,)
        Increasing grid, rad/s.
    H : ndarray, shape (F, m)
        ``H[k, i] = L_i(w[k])`` (complex).
    stable : bool or sequence of m bool
        Closed-loop stability of each loop (one value for all).
    phase_valid : ndarray of bool, shape (F, m), optional
        Grid points where the sign of ``Im L`` can be trusted; a phase crossing is searched for
        only between two such points (default: everywhere).

    Returns
    -------
    list of m Margins
    """
    F, m = H.shape
    stable = [bool(stable)] * m if np.isscalar(stable) or isinstance(stable, bool) else [bool(s) for s in stable]
    lm = np.log(np.maximum(np.abs(H), _TINY))  # an exact zero of L on the grid
    kg, ig = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    wc = _bisect(lambda x: np.log(np.maximum(np.abs(fun(x, ig)), _TINY)), w[kg], w[kg + 1], lm[kg, ig])
    hc = fun(wc, ig) if wc.size else np.zeros(0, complex)
    pm = 180.0 - np.abs(np.degrees(np.angle(hc)))  # phase distance to -1, in [0, 180]
    im = H.imag
    crossing = (np.sign(im[:-1]) != np.sign(im[1:])) & (H.real[:-1] < 0)
    if phase_valid is not None:
        crossing &= phase_valid[:-1] & phase_valid[1:]
    kp, ip = np.nonzero(crossing)
    wp = _bisect(lambda x: fun(x, ip).imag, w[kp], w[kp + 1], im[kp, ip])
    hp = fun(wp, ip) if wp.size else np.zeros(0, complex)
    keep = hp.real < 0
    with np.errstate(divide="ignore"):
        gm = np.abs(20.0 * np.log10(np.abs(hp)))  # gain change (up or down) that reaches -1
    out = []
    for i in range(m):
        gains, pms = wc[ig == i].tolist(), pm[ig == i].tolist()  # ascending frequency
        sel = (ip == i) & keep
        phases, gms = wp[sel].tolist(), gm[sel].tolist()
        delays = [math.radians(p) / c for p, c in zip(pms, gains) if p > 0]
        out.append(Margins(
            gain_margin_db=min(gms) if gms else math.inf,
            phase_margin_deg=min(pms) if pms else math.inf,
            delay_margin=min(delays) if delays else (math.inf if not gains else 0.0),
            crossover=gains[0] if gains else math.nan,
            gain_crossovers=np.array(gains),
            phase_crossovers=np.array(phases),
            stable=stable[i],
        ))
    return out


def loop_margins(L: control.StateSpace, w_min: float | None = None, w_max: float | None = None,
                 points: int = 4000) -> Margins:
    """Margins of the SISO loop ``L`` (see the module docstring), dense state-space evaluation.

    Parameters
    ----------
    L : control.StateSpace
        Loop transfer, continuous or discrete.
    w_min, w_max : float, optional
        Grid limits, rad/s (default: 1e-4 × / 1e3 × the loop's pole and zero magnitudes; the
        Nyquist frequency for discrete loops; see :func:`frequency_range`).
    points : int
        Grid points (log-spaced); each crossing is then refined by bisection.
    """
    discrete = L.isdtime(strict=True)
    roots = np.concatenate([np.asarray(L.poles()), np.asarray(L.zeros())])
    if discrete:
        roots = roots[np.abs(roots) > 0]
        mags = np.abs(np.log(roots)) / L.dt if roots.size else np.array([])
    else:
        mags = np.abs(roots)
    lo, hi = frequency_range(mags, L.dt if discrete else None,
                             lambda x: np.abs(response(L, np.array([x]))), w_min, w_max)
    w = np.geomspace(lo, hi, points)
    cp = np.asarray(control.feedback(L, 1).poles())
    stable = bool(np.all(np.abs(cp) < 1.0)) if discrete else bool(np.all(cp.real < 0))
    return grid_margins(lambda x, _: response(L, x), w, response(L, w)[:, None], stable)[0]
