"""Building the linear model of a line: the seed's blocks (paper Eqs. 28-31, generalised)
and the exact Jacobian of the nonlinear plant, in one zone-ordered state layout.

State layout: zones in web order; within a zone its spans' tensions ``t_<span>``, its idlers'
speeds ``v_<idler>`` and its driven roller's speed ``v_<roller>`` (the master zone: its speed),
then, for a zone with a carriage (a dancer, an accumulator), the carriage's position
``x_<carriage>`` and speed ``xdot_<carriage>``: the paper's block structure
``M_i ż_i = C_i z_i + Σ A_ij z_j + B_i u_i`` holds as it stands, the carriage couples only to
its own zone's tensions (its spans lie in one zone), so a zone's block grows by two states and
no new coupling appears between zones.  An actuated carriage's force input ``u_<carriage>``
(an active dancer) is a second input of its zone's block, ``η/m`` on its own speed row: ``B_i``
gains a column and the blocks stay decoupled in their inputs.

Damped webs (``web.damping`` c > 0, Kelvin-Voigt): the tension states stay the elastic tensions
``t_e = law(λ)``; the span tension that acts on the rollers and that a load cell measures is
``t = t_e + c λ̇/λ``.  The damping adds speed-to-speed terms ``± c R²/(J L)`` (and, mass balance,
tension terms) to the roller rows, and the tension outputs become
``δt = δt_e + c δ(λ̇/λ)``: rows with speed entries (and, mass balance, tension entries) in
:attr:`LinearModel.C_tension` and the outputs ``C_out``; there is no feed-through (D = 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from ..errors import ScalingError
from ..line import Line, Transport
from ..materials import MaterialKind
from ..operating import operating_point
from ..plant import NonlinearPlant
from ..scaling import scaled_parameters
from .. import signals as sig
from ..signals import SignalKind
from .model import Form, LinearModel, ZoneBlock, freeze, measurement_rows

__all__ = ["linearize", "StateLayout", "ModelCache"]


class ModelCache:
    """Linear models of one line and material by frozen roll radii, each built once.

    Designs look at one zone at a time but every zone's block comes from the same assembled
    model: a design over many zones asks this cache instead of linearising per zone.
    """

    def __init__(self, line: "Line", material=None) -> None:
        self.line, self.material = line, material
        self._models: dict[tuple, "LinearModel"] = {}

    def get(self, radius: Mapping[str, float] | None = None) -> "LinearModel":
        key = tuple(sorted((radius or {}).items()))
        if key not in self._models:
            self._models[key] = linearize(self.line, "exact", material=self.material, scaled=False, radius=radius)
        return self._models[key]


@dataclass(frozen=True)
class StateLayout:
    """Where each element's state sits in the linear model.

    Attributes
    ----------
    names : tuple of str
        State names in model order.
    tension : dict span index -> state index
    speed : dict roller index -> state index
    zone_states : dict zone name -> tuple of state indices
    position, carriage_speed : dict carriage index -> state index
    """

    names: tuple[str, ...]
    tension: dict[int, int]
    speed: dict[int, int]
    zone_states: dict[str, tuple[int, ...]]
    position: dict[int, int] = field(default_factory=dict)
    carriage_speed: dict[int, int] = field(default_factory=dict)

    @classmethod
    def of(cls, line: Line) -> "StateLayout":
        names: list[str] = []
        tension: dict[int, int] = {}
        speed: dict[int, int] = {}
        zone_states: dict[str, tuple[int, ...]] = {}
        position: dict[int, int] = {}
        carriage_speed: dict[int, int] = {}
        for z in line.zones:
            start = len(names)
            for j in z.spans:
                tension[j] = len(names)
                names.append(sig.tension(line.spans[j].name))
            for i in (*z.idlers, z.roller):
                speed[i] = len(names)
                names.append(sig.speed(line.rollers[i].name))
            if z.carriage is not None:
                c = line.carriages[z.carriage].name
                position[z.carriage] = len(names)
                names.append(sig.position(c))
                carriage_speed[z.carriage] = len(names)
                names.append(sig.carriage_speed(c))
            zone_states[z.name] = tuple(range(start, len(names)))
        return cls(tuple(names), tension, speed, zone_states, position, carriage_speed)


def _scale(layout: StateLayout, t_ref: float, v_ref: float) -> np.ndarray:
    """``t_ref`` for the tension states, ``v_ref`` for the speeds: the scaling of each state.
    A carriage's position and speed scale by ``v_ref`` too (time stays in seconds, as in the
    paper's scaled model: ``x̃ = x / (v_ref · 1 s)``)."""
    return np.array([t_ref if sig.signal(s).kind is SignalKind.TENSION else v_ref for s in layout.names])


def _resolve(line: Line, radius: Mapping[str, float] | None) -> Line:
    return line.with_radii(radius) if radius else line


def _parse_form(form: Form | str) -> Form:
    try:
        return Form(form)
    except ValueError:
        raise ValueError(f"unknown form {form!r}; expected one of: {', '.join(f.value for f in Form)}") from None


def _parse_material(line: Line, material: MaterialKind | str | None) -> MaterialKind:
    if material is None:
        return line.web.material
    try:
        return MaterialKind(material)
    except ValueError:
        raise ValueError(
            f"unknown material {material!r}; expected one of: {', '.join(k.value for k in MaterialKind)}"
        ) from None


def _seed_rows(line: Line, layout: StateLayout, material: MaterialKind, t_ref: float, v_ref: float):
    """Scaled seed form: mass diagonal, C_full, B_u, B_d as dense arrays (paper Eqs. 28-31)."""
    kin = line.replace(transport=Transport.KINEMATIC)
    par = scaled_parameters(kin, t_ref=t_ref, v_ref=v_ref)
    op = operating_point(kin, material)
    law = line.web.law(material)
    lam_ref = law.stretch(par.t_ref)
    n, n_r = len(layout.names), line.n_rollers
    M = np.zeros(n)
    C = np.zeros((n, n))
    Bu = np.zeros((n, len(line.input_names)))  # the motors, then the actuated carriages
    Bd = np.zeros((n, n_r))
    # spans, Eq. 26 linearised: γ δt̃' = κ̄ (δṽ_down - δṽ_up), κ̄ with the span's own stretch
    for j, s in enumerate(line.spans):
        row = layout.tension[j]
        kappa = float(law.kappa(op.stretch[s.name], lam_ref))
        M[row] = par.spans[s.name].gamma
        C[row, layout.speed[j + 1]] += kappa
        C[row, layout.speed[j]] -= kappa
    # rollers, Eqs. 23 and 25 linearised (the seed drops the derivative of the ξ ṽ² term)
    col = {i: c for c, i in enumerate(line.driven)}
    last = n_r - 1
    for i, r in enumerate(line.rollers):
        p = par.rollers[r.name]
        row = layout.speed[i]
        if i == 0:  # unwind, Eq. 28
            M[row] = p.tau * p.psi
            C[row, row] = -1.0 / p.R_tilde
            C[row, layout.tension[0]] = p.alpha * p.R_tilde
        elif i == last:  # rewind, Eq. 31
            M[row] = p.tau * p.psi
            C[row, row] = -1.0 / p.R_tilde
            C[row, layout.tension[last - 1]] = -p.alpha * p.R_tilde
        else:  # Eqs. 29, 30 (idle: no input)
            M[row] = p.tau
            C[row, row] = -1.0
            C[row, layout.tension[i]] += p.alpha
            C[row, layout.tension[i - 1]] -= p.alpha
        if r.is_driven:
            Bu[row, col[i]] = p.omega
        # a torque disturbance enters like a unit-gain motor: Ω / η
        R = r.core_radius if r.is_roll else r.radius
        Bd[row, i] = R / (r.friction * par.v_ref)
    # Kelvin-Voigt damping: the tension on the rollers is t̃_e + ζ (ṽ_down - ṽ_up) (kinematic
    # span): each roller row's tension coefficient carries over to the span's two speeds
    T = np.zeros((line.n_spans, n))
    for j, s in enumerate(line.spans):
        tj, up, down = layout.tension[j], layout.speed[j], layout.speed[j + 1]
        T[j, tj] = 1.0
        zeta = par.spans[s.name].zeta
        if zeta == 0.0:
            continue
        T[j, down] += zeta
        T[j, up] -= zeta
        for row in (up, down):
            a = C[row, tj]
            C[row, down] += a * zeta
            C[row, up] -= a * zeta
    _seed_carriage_rows(line, layout, par, M, C, T)
    for a, k in enumerate(line.actuated):  # m δx̃dot' = ... + η u / v_ref (an active dancer's force)
        Bu[layout.carriage_speed[k], len(line.driven) + a] = line.carriages[k].force_gain / par.v_ref
    return M, C, Bu, Bd, T, par.t_ref, par.v_ref


def _seed_carriage_rows(line: Line, layout: StateLayout, par, M: np.ndarray, C: np.ndarray, T: np.ndarray) -> None:
    """The carriages in the seed's scaled variables (the paper has none; tensionctl.carriage).

    Span rows: Eq. 12's moving-roller term, ``γ δt̃' = κ̄ (δṽ_down - δṽ_up + g δx̃dot)`` (γ at
    the file's span lengths); a damped span's tension ``t̃_e + ζ(...)`` carries it too.  Carriage
    rows: ``δx̃' = δx̃dot`` and ``m δx̃dot' = -(t_ref/v_ref) g Σ δt̃_j - c δx̃dot - k δx̃`` (Newton's
    law on the carriage divided by ``v_ref``; an actuated carriage's ``+ η u / v_ref`` is its
    input column, written by :func:`_seed_rows`).
    """
    for k, c in enumerate(line.carriages):
        ix, iv = layout.position[k], layout.carriage_speed[k]
        for name in c.spans:
            j = line.span_index(name)
            tj, up, down = layout.tension[j], layout.speed[j], layout.speed[j + 1]
            C[tj, iv] += c.geometry * C[tj, down]
            zeta = par.spans[name].zeta
            if zeta:
                T[j, iv] += zeta * c.geometry
                for row in (up, down):
                    C[row, iv] += C[row, tj] * zeta * c.geometry
        M[ix], M[iv] = 1.0, c.mass
        C[ix, iv] = 1.0
        C[iv, ix] -= c.stiffness
        C[iv, iv] -= c.damping
        for name in c.spans:
            C[iv] -= c.geometry * par.t_ref / par.v_ref * T[line.span_index(name)]


def _exact_rows(line: Line, layout: StateLayout, material: MaterialKind, transport: Transport,
                t_ref: float, v_ref: float):
    """Exact Jacobian of the plant in physical tension/speed coordinates, radius frozen."""
    plant = NonlinearPlant(line, material=material, transport=transport)
    x0, u0 = plant.x0, plant.u0
    Jp = plant.jacobian(0.0, x0, u0)
    Bp = plant.input_jacobian(0.0, x0, u0)
    Ep = plant.disturbance_jacobian(0.0, x0)
    n = len(layout.names)
    idx = np.zeros(n, dtype=int)
    fac = np.ones(n)
    stiff = np.asarray(plant.law.stiffness(x0[plant._lam]), float)
    for j, row in layout.tension.items():
        idx[row] = plant.n_rollers + j
        fac[row] = stiff[j]  # δt = (dt/dλ) δλ
    for i, row in layout.speed.items():
        idx[row] = i
    for k, row in layout.position.items():
        idx[row] = plant.layout.position(line.carriages[k].name)
    for k, row in layout.carriage_speed.items():
        idx[row] = plant.layout.carriage_speed(line.carriages[k].name)
    C = fac[:, None] * Jp[np.ix_(idx, idx)] / fac[None, :]
    Bu = fac[:, None] * Bp[idx]
    Bd = fac[:, None] * Ep[idx]
    # measured span tensions in the model's states: δt = (∂t/∂x) δx with δλ = δt_e / (dt/dλ)
    T = np.zeros((line.n_spans, n))
    if plant.damping == 0.0:
        for j, row in layout.tension.items():
            T[j, row] = 1.0
    else:
        T = plant.tension_jacobian(x0)[:, idx] / fac[None, :]
    return np.ones(n), C, Bu, Bd, T


def linearize(
    line: Line,
    form: Form | str = Form.EXACT,
    material: MaterialKind | str | None = None,
    scaled: bool = False,
    radius: Mapping[str, float] | None = None,
    *,
    transport: Transport | str | None = None,
    t_ref: float | None = None,
    v_ref: float | None = None,
) -> LinearModel:
    """Linear model of ``line`` around its operating point.

    Parameters
    ----------
    line : Line
    form : {"exact", "seed"}
        ``seed``: the paper's Eqs. 28-31 (scaled variables, Ω as MODEL.md defines it),
        generalised to zones with idlers and a master anywhere; kinematic transport by
        definition.  ``exact``: the Jacobian of :class:`~tensionctl.NonlinearPlant` in
        tension/speed coordinates, including the ξ term the paper drops, for the line's
        transport (or ``transport``).
    material : {"neo-hookean", "hookean"}, optional
        Which law's stiffness the model uses (default the line's): design on the Hookean κ̄*,
        verify on the Neo-Hookean plant.
    scaled : bool
        States in the paper's scaled variables δt̃, δṽ (True) or in N and m/s (False).
    radius : mapping roll name -> radius (m), optional
        Freeze the unwind/rewind at these radii instead of the line's; each must lie in
        [core, full].  The model is LTI at each radius.
    transport : {"kinematic", "mass-balance"}, optional
        Exact form only: span model (default the line's).
    t_ref, v_ref : float, optional
        Scaling references (default: largest setpoint, line speed).

    Returns
    -------
    LinearModel

    Raises
    ------
    ValueError
        Unknown form, material or transport; :class:`~tensionctl.LineError` for a radius
        outside [core, full]; :class:`~tensionctl.ScalingError` for the seed form of a line
        with a frictionless roller.
    """
    form = _parse_form(form)
    mat = _parse_material(line, material)
    line = _resolve(line, radius)
    layout = StateLayout.of(line)
    if form is Form.SEED:
        if transport is not None and Transport(transport) is not Transport.KINEMATIC:
            raise ValueError("the seed form is the paper's kinematic model; use form='exact' for mass-balance")
        tr = Transport.KINEMATIC
        M, C, Bu, Bd, T, t_ref, v_ref = _seed_rows(line, layout, mat, t_ref, v_ref)
        # seed rows are scaled: to physical units with D = diag(t_ref | v_ref)
        scale = _scale(layout, t_ref, v_ref)
        if not scaled:
            C = scale[:, None] * C / scale[None, :]
            Bu, Bd = scale[:, None] * Bu, scale[:, None] * Bd
            T = t_ref * T / scale[None, :]
    else:
        tr = line.transport if transport is None else Transport(transport)
        t_ref = line.reference_tension if t_ref is None else float(t_ref)
        v_ref = line.speed if v_ref is None else float(v_ref)
        if not (t_ref > 0 and v_ref > 0):
            raise ScalingError(f"t_ref and v_ref must be positive (got {t_ref!r}, {v_ref!r})")
        M, C, Bu, Bd, T = _exact_rows(line, layout, mat, tr, t_ref, v_ref)
        scale = _scale(layout, t_ref, v_ref)
        if scaled:
            C = C * scale[None, :] / scale[:, None]
            Bu, Bd = Bu / scale[:, None], Bd / scale[:, None]
            T = T * scale[None, :] / t_ref
    return _assemble(line, form, mat, tr, scaled, t_ref, v_ref, layout, M, C, Bu, Bd, T)


def _assemble(line, form, mat, tr, scaled, t_ref, v_ref, layout, M, C, Bu, Bd, T) -> LinearModel:
    names = layout.names
    inputs = line.input_names  # the motors, then the actuated carriages' force inputs
    dist = tuple(sig.disturbance(r.name) for r in line.rollers)
    outputs = [sig.tension(line.spans[z.setpoint_span].name) for z in line.zones if z.setpoint_span is not None]
    outputs += [sig.speed(line.rollers[i].name) for i in line.driven]
    outputs += [sig.position(c.name) for c in line.carriages]
    Cy = measurement_rows(line, names, T, outputs)

    zone_index = np.empty(len(names), dtype=int)
    for k, z in enumerate(line.zones):
        zone_index[list(layout.zone_states[z.name])] = k
    rows_nz, cols_nz = np.nonzero(C)
    coupled: dict[int, set[int]] = {}
    for a, b in set(zip(zone_index[rows_nz].tolist(), zone_index[cols_nz].tolist())):
        if a != b:
            coupled.setdefault(a, set()).add(b)
    blocks = {}
    for z in line.zones:
        rows = np.array(layout.zone_states[z.name])
        own = {names[r] for r in rows}
        couplings = {}
        for k in sorted(coupled.get(int(zone_index[rows[0]]), ())):
            other = line.zones[k]
            couplings[other.name] = C[np.ix_(rows, np.array(layout.zone_states[other.name]))].copy()
        dcols = [*z.idlers, z.roller]
        ucols = [list(line.driven).index(z.roller)]
        if z.carriage is not None and z.carriage in line.actuated:  # an active dancer: its own zone's input
            ucols.append(len(line.driven) + line.actuated.index(z.carriage))
        blocks[z.name] = ZoneBlock(
            name=z.name,
            kind=z.kind,
            states=tuple(names[r] for r in rows),
            inputs=tuple(inputs[c] for c in ucols),
            disturbances=tuple(dist[i] for i in dcols),
            outputs=tuple(o for o in outputs if o in own),
            M=np.diag(M[rows]),
            C=C[np.ix_(rows, rows)].copy(),
            B=Bu[rows][:, ucols].copy(),
            E=Bd[rows][:, dcols].copy(),
            A=freeze(couplings),
        )
    op = operating_point(line, mat, tr)
    x_op = {}
    for j, row in layout.tension.items():
        x_op[names[row]] = op.tension[line.spans[j].name]
    for i, row in layout.speed.items():
        x_op[names[row]] = op.speed[line.rollers[i].name]
    for k, row in layout.position.items():
        x_op[names[row]] = op.position[line.carriages[k].name]
        x_op[names[layout.carriage_speed[k]]] = 0.0
    return LinearModel(
        line=line,
        form=form,
        material=mat,
        transport=tr,
        scaled=bool(scaled),
        t_ref=float(t_ref),
        v_ref=float(v_ref),
        states=names,
        inputs=inputs,
        disturbances=dist,
        outputs=tuple(outputs),
        M=np.asarray(M, float),
        C_full=sp.csr_array(C),
        B_u=sp.csr_array(Bu),
        B_d=sp.csr_array(Bd),
        C_out=sp.csr_array(Cy),
        C_tension=sp.csr_array(T),
        zones=freeze(blocks),
        x_op=freeze(x_op),
    )
