"""Stability margins of a SISO loop from its state-space model, by a dense frequency grid and
root refinement (safeguarded Illinois) (python-control's SISO margin routines convert to transfer functions and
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


def _shared_sections(fun: ResponseFn, loops: np.ndarray, transform: Callable[[np.ndarray], np.ndarray],
                     x0: np.ndarray, x1: np.ndarray, f0: np.ndarray, f1: np.ndarray, rtol: float,
                     sections: int = 4) -> None:
    """Shrink brackets (log frequency, updated in place) that several crossings share, by
    splitting each shared bracket into ``sections`` at common points: one response evaluation at
    a point serves every loop crossing in it (:meth:`loop` of a MIMO evaluator evaluates each
    distinct frequency once), where separate secant steps would each cost one."""
    while True:
        live = np.nonzero(np.abs(x1 - x0) > rtol)[0]
        if live.size < 2:
            return
        _, group, count = np.unique(np.stack([x0[live], x1[live]], axis=1), axis=0, return_inverse=True,
                                    return_counts=True)
        sel = live[count[group.ravel()] >= 2]
        if not sel.size:
            return
        t = np.arange(1, sections) / sections
        pts = x0[sel, None] + (x1[sel] - x0[sel])[:, None] * t[None, :]  # (K, sections - 1)
        fp = transform(fun(np.exp(pts.ravel()), np.repeat(loops[sel], sections - 1))).reshape(pts.shape)
        xs = np.concatenate([x0[sel, None], pts, x1[sel, None]], axis=1)
        fs = np.concatenate([f0[sel, None], fp, f1[sel, None]], axis=1)
        change = np.sign(fs[:, :-1]) != np.sign(fs[:, 1:])
        k = np.argmax(change, axis=1)  # first sub-bracket with a sign change (one exists)
        r = np.arange(sel.size)
        x0[sel], x1[sel], f0[sel], f1[sel] = xs[r, k], xs[r, k + 1], fs[r, k], fs[r, k + 1]


def _roots(fun: ResponseFn, loops: np.ndarray, transform: Callable[[np.ndarray], np.ndarray], a: np.ndarray,
           b: np.ndarray, fa: np.ndarray, fb: np.ndarray, rtol: float = 1e-12,
           iters: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Sign changes of ``f_k = transform(L_{loops[k]})`` in the brackets ``[a_k, b_k]`` (rad/s,
    shape (K,)), all at once; ``fa = f(a)``, ``fb = f(b)``.

    Brackets shared by several crossings are first shrunk together (:func:`_shared_sections`);
    then the Illinois method (regula falsi with the value at a twice-kept end halved) in log
    frequency, a candidate outside the bracket (or not finite) replaced by the midpoint; each
    iteration is one call of ``fun`` for the pending brackets.  A bracket is done when it is
    narrower than ``rtol`` (relative) or when the next step would move by less than ``rtol / 10``
    (superlinear convergence: the iterate is then as accurate).

    Returns
    -------
    roots : ndarray, shape (K,)
        rad/s.
    L : ndarray, shape (K,)
        Response at the last point evaluated for each bracket (within ``rtol`` of the root).
    """
    x0, x1, f0, f1 = (np.array(v, dtype=float) for v in (np.log(a), np.log(b), fa, fb))
    loops = np.asarray(loops, int)
    _shared_sections(fun, loops, transform, x0, x1, f0, f1, rtol)
    root = 0.5 * (x0 + x1)
    last = np.full(x0.size, np.nan, complex)
    todo = np.arange(x0.size)
    for _ in range(iters):
        if not todo.size:
            break
        u0, u1, g0, g1 = x0[todo], x1[todo], f0[todo], f1[todo]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = u1 - g1 * (u1 - u0) / (g1 - g0)
        lo, hi = np.minimum(u0, u1), np.maximum(u0, u1)
        c = np.where(np.isfinite(c) & (c > lo) & (c < hi), c, 0.5 * (u0 + u1))
        done = (hi - lo <= rtol) | (np.abs(c - u1) <= 0.1 * rtol)
        root[todo[done]] = c[done]
        todo, c, u1, g0, g1 = todo[~done], c[~done], u1[~done], g0[~done], g1[~done]
        if not todo.size:
            break
        hc = fun(np.exp(c), loops[todo])
        last[todo] = hc
        fc = np.asarray(transform(hc), float)
        flip = np.sign(fc) != np.sign(g1)
        x0[todo] = np.where(flip, u1, x0[todo])
        f0[todo] = np.where(flip, g1, 0.5 * g0)
        x1[todo], f1[todo] = c, fc
        hit = fc == 0
        root[todo[hit]] = c[hit]
        todo = todo[~hit]
    root[todo] = 0.5 * (x0[todo] + x1[todo])
    root = np.exp(root)
    again = np.nonzero(np.isnan(last))[0]  # never evaluated inside (bracket already converged)
    if again.size:
        last[again] = fun(root[again], loops[again])
    return root, last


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


def _log_gain(H: np.ndarray) -> np.ndarray:
    """``ln |L|`` (an exact zero of ``L`` kept finite)."""
    return np.log(np.maximum(np.abs(H), _TINY))


def _sin_phase(H: np.ndarray) -> np.ndarray:
    """``Im L / |L|``: the sign of ``Im L``, scaled for the secant steps."""
    return H.imag / np.maximum(np.abs(H), _TINY)


def grid_margins(fun: ResponseFn, w: np.ndarray, H: np.ndarray, stable: bool | Sequence[bool],
                 phase_valid: np.ndarray | None = None) -> list[Margins]:
    """Margins of ``m`` loops from their responses on a grid, every crossing refined to 1e-12
    relative (:func:`_roots`, all crossings of one iteration in one call of ``fun``).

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
    lm = _log_gain(H)
    kg, ig = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    wc, hc = _roots(fun, ig, _log_gain, w[kg], w[kg + 1], lm[kg, ig], lm[kg + 1, ig])
    pm = 180.0 - np.abs(np.degrees(np.angle(hc)))  # phase distance to -1, in [0, 180]
    im = _sin_phase(H)
    crossing = (np.sign(im[:-1]) != np.sign(im[1:])) & (H.real[:-1] < 0)
    if phase_valid is not None:
        crossing &= phase_valid[:-1] & phase_valid[1:]
    kp, ip = np.nonzero(crossing)
    wp, hp = _roots(fun, ip, _sin_phase, w[kp], w[kp + 1], im[kp, ip], im[kp + 1, ip])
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
        Grid points (log-spaced); each crossing is then refined (:func:`_roots`).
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
