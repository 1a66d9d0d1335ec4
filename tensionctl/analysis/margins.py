"""Stability margins of a SISO loop from its state-space model, by a dense frequency grid and
root refinement (safeguarded Illinois) (python-control's SISO margin routines convert to transfer functions and
are fragile at high order, so every crossing is found here directly).

For a loop ``L`` (continuous, or discrete with sample time ``dt``), as MATLAB's ``allmargin``:

* gain crossovers ω_c: ``|L(jω_c)| = 1``; phase margin at each ``180° - |∠L(jω_c)|`` (∠ in
  (-180°, 180°]): the phase change that would put the loop on -1;
* phase crossovers ω_p: ``∠L(jω_p) = -180°`` (``L`` real and negative); gain margin at each
  ``|20 log10 |L(jω_p)||``, the gain change, up or down, that would put the loop on -1 (a
  crossing with ``|L| > 1`` is a lower gain margin: the loop goes unstable when the gain is
  *reduced*).  The ends of the frequency axis count: ``ω = 0`` when ``L(0)`` is finite and
  negative, and for sampled loops the Nyquist point ``z = -1`` (``ω = π/dt``), where the response
  of a real loop is real (continuous loops: ``ω → ∞`` when ``D < 0``).  A closed-loop pole
  crosses the stability boundary exactly there when the gain is scaled by ``1 / |L|``;
* delay margin: ``min PM_i / ω_ci`` (s; in samples ``/ dt`` for sampled loops);
* closed-loop stability of ``L / (1 + L)`` from its poles (margins of an unstable loop mean nothing).

The margins are checked against closed forms and, independently, against bisection on the
closed-loop eigenvalues of the loop scaled by a real gain or rotated by ``e^{∓jφ}``
(``tests/analysis/test_margins_eigen.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import control
import numpy as np

__all__ = ["Margins", "ResponseFn", "axis_ends", "end_crossings", "frequency_range", "grid_margins", "loop_margins",
           "response", "response_at"]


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
        All crossing frequencies found, rad/s (the ends ``0`` and ``π/dt`` included where they
        are crossings).
    stable : bool
        Closed loop ``L/(1+L)`` stable.
    gain_margin_up_db, gain_margin_down_db : float
        Smallest gain increase and smallest gain reduction that reach -1, dB, both >= 0 (inf if
        none); ``gain_margin_db`` is the smaller.
    gm_frequency : float
        Phase crossover of ``gain_margin_db``, rad/s (nan if none).
    pm_frequency : float
        Gain crossover of ``phase_margin_deg``, rad/s (nan if none).
    dm_frequency : float
        Gain crossover of ``delay_margin``, rad/s (nan if none).
    dt : float or None
        Sample time of a sampled loop, s (None: continuous).
    """

    gain_margin_db: float
    phase_margin_deg: float
    delay_margin: float
    crossover: float
    gain_crossovers: np.ndarray
    phase_crossovers: np.ndarray
    stable: bool
    gain_margin_up_db: float = math.inf
    gain_margin_down_db: float = math.inf
    gm_frequency: float = math.nan
    pm_frequency: float = math.nan
    dm_frequency: float = math.nan
    dt: float | None = None

    @property
    def delay_margin_samples(self) -> float:
        """Delay margin in sample periods (sampled loops; nan for continuous ones)."""
        return self.delay_margin / self.dt if self.dt else math.nan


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


_PROBE_BELOW = 0.3
"""A grid point where ``|f|`` (``ln |L|`` or ``Im L / |L|``) has a local minimum below this, with
no sign change next to it, is probed for a crossing pair hidden between its neighbours."""
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _hidden_pairs(fun: ResponseFn, loops: np.ndarray, transform: Callable[[np.ndarray], np.ndarray],
                  w: np.ndarray, f: np.ndarray, k: np.ndarray, iters: int = 24) -> tuple[np.ndarray, ...]:
    """Crossing pairs of ``f = transform(L)`` hidden between grid points: at each candidate
    ``k`` (``f[k]`` a local minimum of ``|f|`` with ``f[k-1], f[k], f[k+1]`` of one sign), a
    golden-section search of ``sign(f[k]) f`` on ``[w[k-1], w[k+1]]`` (log frequency) for a point
    of the other sign; where one is found, the two brackets on either side of it.

    Parameters
    ----------
    loops, k : ndarray of int, shape (K,)
        Loop and grid index of each candidate; ``f`` is that loop's column on the grid
        (``f[k]`` of shape (K,) at ``k``, likewise ``k - 1`` and ``k + 1``: pass ``f[k-1:k+2]``
        stacked as shape (3, K)).

    Returns
    -------
    a, b, fa, fb, loops : ndarray
        Brackets (rad/s) with the values of ``f`` at their ends, two per pair found.
    """
    lo, hi = np.log(w[k - 1]), np.log(w[k + 1])
    s = np.sign(f[1])
    x1, x2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
    g1 = s * transform(fun(np.exp(x1), loops))
    g2 = s * transform(fun(np.exp(x2), loops))
    best_x, best_g = np.where(g1 < g2, x1, x2), np.minimum(g1, g2)
    for _ in range(iters):
        if np.all(best_g < 0):
            break
        left = g1 < g2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x_new = np.where(left, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
        g_new = s * transform(fun(np.exp(x_new), loops))
        x1, x2, g1, g2 = (np.where(left, x_new, x2), np.where(left, x1, x_new),
                          np.where(left, g_new, g1), np.where(left, g1, g_new))
        better = g_new < best_g
        best_x, best_g = np.where(better, x_new, best_x), np.where(better, g_new, best_g)
    hit = np.nonzero(best_g < 0)[0]
    wm, fm = np.exp(best_x[hit]), s[hit] * best_g[hit]
    a = np.concatenate([w[k[hit] - 1], wm])
    b = np.concatenate([wm, w[k[hit] + 1]])
    fa = np.concatenate([f[0][hit], fm])
    fb = np.concatenate([fm, f[2][hit]])
    return a, b, fa, fb, np.concatenate([loops[hit], loops[hit]])


def _candidates(f: np.ndarray, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Grid index and loop of every interior local minimum of ``|f|`` (shape (F, m)) below
    ``_PROBE_BELOW`` with one sign on it and both neighbours (and ``extra`` true there)."""
    a, c, b = f[:-2], f[1:-1], f[2:]
    ok = ((np.sign(a) == np.sign(c)) & (np.sign(b) == np.sign(c)) & (np.abs(c) < np.abs(a))
          & (np.abs(c) <= np.abs(b)) & (np.abs(c) < _PROBE_BELOW) & (c != 0))
    if extra is not None:
        ok &= extra[1:-1]
    k, i = np.nonzero(ok)
    return k + 1, i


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


_REAL_END = 1e-9
"""``|Im L| <= _REAL_END |L|``: the response at an end of the frequency axis counts as real."""


def end_crossings(H: np.ndarray) -> np.ndarray:
    """Which responses at an end of the frequency axis (``ω = 0``, ``z = -1``, ``ω → ∞``) are
    phase crossings: finite, real (to ``_REAL_END``) and negative.  ``H`` any shape (complex)."""
    H = np.asarray(H, complex)
    with np.errstate(invalid="ignore"):
        return np.isfinite(H) & (H.real < 0) & (np.abs(H.imag) <= _REAL_END * np.abs(H))


def grid_margins(fun: ResponseFn, w: np.ndarray, H: np.ndarray, stable: bool | Sequence[bool],
                 phase_valid: np.ndarray | None = None,
                 ends: Sequence[tuple[float, np.ndarray]] = (), dt: float | None = None) -> list[Margins]:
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
    ends : sequence of (float, ndarray of shape (m,))
        Responses at the ends of the frequency axis beyond the grid, with their frequency (rad/s):
        ``(0, L(0))``, ``(π/dt, L(-1))`` for sampled loops, ``(inf, D)`` for continuous ones with
        a feedthrough; each that is real and negative (:func:`end_crossings`) is a phase
        crossing there (non-finite entries are ignored: an integrator at ``ω = 0``).
    dt : float, optional
        Sample time of sampled loops, s (kept in the result for the delay margin in samples).

    Returns
    -------
    list of m Margins
    """
    F, m = H.shape
    stable = [bool(stable)] * m if np.isscalar(stable) or isinstance(stable, bool) else [bool(s) for s in stable]
    lm = _log_gain(H)
    kg, ig = np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    # crossing pairs between grid points (a resonance peak just reaching |L| = 1, a notch)
    kq, iq = _candidates(lm)
    pa, pb, pfa, pfb, pi = _hidden_pairs(fun, iq, _log_gain, w, np.stack([lm[kq - 1, iq], lm[kq, iq], lm[kq + 1, iq]]), kq) \
        if kq.size else (np.zeros(0),) * 4 + (np.zeros(0, int),)
    ig_all = np.concatenate([ig, pi])
    wc, hc = _roots(fun, ig_all, _log_gain, np.concatenate([w[kg], pa]), np.concatenate([w[kg + 1], pb]),
                    np.concatenate([lm[kg, ig], pfa]), np.concatenate([lm[kg + 1, ig], pfb]))
    ig = ig_all
    pm = 180.0 - np.abs(np.degrees(np.angle(hc)))  # phase distance to -1, in [0, 180]
    im = _sin_phase(H)
    # Im L changes sign with Re L < 0 at either end of the interval (the crossing may sit next to
    # a point where Re L has just turned positive); crossings found at Re L > 0 are dropped below
    crossing = (np.sign(im[:-1]) != np.sign(im[1:])) & ((H.real[:-1] < 0) | (H.real[1:] < 0))
    if phase_valid is not None:
        crossing &= phase_valid[:-1] & phase_valid[1:]
    kp, ip = np.nonzero(crossing)
    # crossing pairs of the negative real axis between grid points (the Nyquist curve dipping
    # across it and back within one or two grid intervals)
    valid = H.real < 0 if phase_valid is None else (H.real < 0) & phase_valid
    kq, iq = _candidates(im, valid)
    pa, pb, pfa, pfb, pi = _hidden_pairs(fun, iq, _sin_phase, w, np.stack([im[kq - 1, iq], im[kq, iq], im[kq + 1, iq]]), kq) \
        if kq.size else (np.zeros(0),) * 4 + (np.zeros(0, int),)
    wp, hp = _roots(fun, np.concatenate([ip, pi]), _sin_phase, np.concatenate([w[kp], pa]),
                    np.concatenate([w[kp + 1], pb]), np.concatenate([im[kp, ip], pfa]),
                    np.concatenate([im[kp + 1, ip], pfb]))
    ip = np.concatenate([ip, pi])
    keep = hp.real < 0
    wp, hp, ip = wp[keep], hp[keep], ip[keep]
    for w_end, H_end in ends:
        H_end = np.broadcast_to(np.asarray(H_end, complex), (m,))
        at = np.nonzero(end_crossings(H_end))[0]
        wp = np.concatenate([wp, np.full(at.size, float(w_end))])
        hp = np.concatenate([hp, H_end[at]])
        ip = np.concatenate([ip, at])
    with np.errstate(divide="ignore"):
        gdb = 20.0 * np.log10(np.abs(hp))  # < 0: the gain may rise by -gdb; > 0: it may fall by gdb
    out = []
    for i in range(m):
        order = np.argsort(wc[ig == i], kind="stable")
        gains, pms = wc[ig == i][order], pm[ig == i][order]  # ascending frequency
        sel = ip == i
        phases, g = wp[sel], gdb[sel]
        o = np.argsort(phases, kind="stable")
        phases, g = phases[o], g[o]
        up = -g[g <= 0]
        down = g[g > 0]
        gm_up = float(up.min()) if up.size else math.inf
        gm_down = float(down.min()) if down.size else math.inf
        gm = min(gm_up, gm_down)
        gm_w = float(phases[np.argmin(np.abs(g))]) if g.size else math.nan
        k_pm = int(np.argmin(pms)) if pms.size else -1
        pos = pms > 0
        delays = np.radians(pms[pos]) / gains[pos]
        k_dm = int(np.argmin(delays)) if delays.size else -1
        out.append(Margins(
            gain_margin_db=gm,
            phase_margin_deg=float(pms[k_pm]) if pms.size else math.inf,
            delay_margin=float(delays[k_dm]) if delays.size else (math.inf if not gains.size else 0.0),
            crossover=float(gains[0]) if gains.size else math.nan,
            gain_crossovers=np.array(gains),
            phase_crossovers=np.array(phases),
            stable=stable[i],
            gain_margin_up_db=gm_up,
            gain_margin_down_db=gm_down,
            gm_frequency=gm_w,
            pm_frequency=float(gains[k_pm]) if pms.size else math.nan,
            dm_frequency=float(gains[pos][k_dm]) if delays.size else (
                float(gains[np.argmin(pms)]) if gains.size else math.nan),
            dt=dt,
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
    return grid_margins(lambda x, _: response(L, x), w, response(L, w)[:, None], stable,
                        ends=axis_ends(L), dt=L.dt if discrete else None)[0]


def response_at(L: control.StateSpace, z: complex) -> complex:
    """``L`` at the point ``z`` of the complex plane (``s`` or ``z``), by a dense solve; inf where
    ``z`` is a pole (an integrator at ``ω = 0``)."""
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    if A.shape[0] == 0:
        return complex(D[0, 0])
    try:
        with np.errstate(all="ignore"):
            x = np.linalg.solve(z * np.eye(A.shape[0]) - A, B)
        val = complex((C @ x)[0, 0] + D[0, 0])
    except np.linalg.LinAlgError:
        return complex(math.inf)
    return val if np.isfinite(val) and abs(val) < _END_TRUST else complex(math.inf)


_END_TRUST = 1e12
"""``|L|`` at an end of the frequency axis above which it is taken as a pole (rounding of a solve
next to a singular matrix)."""


def axis_ends(L: control.StateSpace) -> list[tuple[float, np.ndarray]]:
    """The responses at the ends of the frequency axis, for :func:`grid_margins`: ``ω = 0`` and
    ``z = -1`` (``ω = π/dt``) for sampled loops; ``ω = 0`` and ``ω → ∞`` (the feedthrough ``D``)
    for continuous ones.  The points are evaluated exactly (``z = -1``, not ``e^{jπ}``), so that
    the response of a real loop is real there."""
    if L.isdtime(strict=True):
        return [(0.0, np.array([response_at(L, 1.0)])), (math.pi / L.dt, np.array([response_at(L, -1.0)]))]
    return [(0.0, np.array([response_at(L, 0.0)])), (math.inf, np.array([complex(np.asarray(L.D)[0, 0])]))]
