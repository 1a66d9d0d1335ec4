"""Drive units: the parameter list written next to the generated code.

A drive's parameter list names a speed controller by its proportional gain and its integral
(reset) time ``Tn = Kp / Ki``, and a winder block takes the feed-forward in parts.  For each
controller this module lists

* PI: per zone and schedule radius, the speed and tension loops' ``kp``, ``ki`` and
  ``Tn = kp/ki`` (s), the speed loop's gain also as a drive states it, ``η kp R`` in N m per
  rad/s of roller speed error, and the filters' cut-offs and time constants;
* the feed-forward of every driven roller split into its named torques (N m):
  inertia compensation ``J(R) a / R`` (``a`` the roller's surface acceleration), friction
  compensation ``b_f v / R``, tension torque ``(t_in - t_out) R`` and, on the rolls, the
  winding term of the roll equation, with the constants each needs and their values at the
  operating point.

Per-unit values (rated torque and speed per drive) are not given: the line file has no rated
torque, rated speed or gear ratio yet.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import equations as eq
from .._version import __version__
from ..design.base import Controller
from ..design.gains import fingerprint
from ..design.pi import PIController
from ..design._kernel_arrays import compiled_step

__all__ = ["drive_parameters"]


def _fl(x: Any) -> Any:
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_fl(v) for v in x]
    return float(x)


def _pi_loops(ctrl: PIController) -> list[dict[str, Any]]:
    line = ctrl.line
    Ts = ctrl.sample_time
    out = []
    for z in ctrl.zones:
        roller = line.rollers[line.roller_index(z.roller)]
        radii = np.asarray(z.radii, float)
        kp = np.array([g.kp for g in z.speed])
        ki = np.array([g.ki for g in z.speed])
        entry: dict[str, Any] = {
            "zone": z.zone,
            "roller": z.roller,
            "input": f"u_{z.roller}",
            "torque_gain_Nm_per_unit": float(roller.torque_gain),
            "schedule": ({"roll": z.roll, "radius_m": _fl(radii),
                          "between points": "linear in the measured radius, clamped at the ends"}
                         if z.roll else {"roll": None, "radius_m": _fl(radii)}),
            "speed_loop": {
                "kp_input_per_m_s": _fl(kp),
                "ki_input_per_m": _fl(ki),
                "Tn_s": _fl(kp / ki),
                "Kp_drive_Nm_per_rad_s": _fl(roller.torque_gain * kp * radii),
                "Kp_drive_note": "torque per roller angular-speed error: torque_gain * kp * R",
                **({"ki_per_sample": _fl(ki * Ts)} if Ts else {}),
            },
        }
        if z.tension is not None:
            kpt = np.array([g.kp for g in z.tension])
            kit = np.array([g.ki for g in z.tension])
            entry["load_cell"] = f"t_{z.load_cell}"
            entry["tension_loop"] = {
                "kp_m_s_per_N": _fl(kpt),
                "ki_m_s_per_N_s": _fl(kit),
                "Tn_s": _fl(kpt / kit),
                "output": "correction of the speed reference of the speed loop, m/s",
                **({"ki_per_sample": _fl(kit * Ts)} if Ts else {}),
            }
            for key, cut in (("load_cell_filter", z.tension_filter), ("setpoint_filter", z.reference_filter)):
                entry[key] = None if cut is None else {"cutoff_rad_s": _fl(cut),
                                                       "time_constant_s": _fl([1.0 / c for c in cut])}
        out.append(entry)
    return out


def _feedforward(ctrl: Controller) -> dict[str, Any]:
    FF = compiled_step(ctrl).feedforward
    radius, inertia, friction, gain, roll_sign, core = FF.radius, FF.inertia, FF.friction, FF.gain, FF.roll_sign, FF.core
    t0, ratio, zone_of_span, setpoint, driven, u0 = FF.t0, FF.ratio, FF.zone_of_span, FF.setpoint, FF.driven, FF.u0
    c_h, k_rho, enabled, jdot = FF.c_h, FF.k_rho, FF.enabled, FF.jdot
    line, op = ctrl.line, ctrl.op
    setpoints = [line.spans[int(j)].name for j in setpoint]
    ns = len(t0)
    rollers = []
    for a, i in enumerate(int(i) for i in driven):
        r = line.rollers[i]
        roll = r.is_roll
        R = float(op.radius[r.name]) if roll else float(radius[i])
        J = eq.roll_inertia(float(inertia[i]), k_rho, R, float(core[i])) if roll else float(inertia[i])
        v = float(ratio[i]) * line.speed
        spans_in = [int(i) - 1] if i >= 1 else []
        spans_out = [int(i)] if i < ns else []

        def steady(j: int) -> dict[str, Any]:
            return {"span": line.spans[j].name, "steady_tension_N": float(t0[j]),
                    "follows_setpoint_of": setpoints[int(zone_of_span[j])],
                    "rule": "t = steady tension + (setpoint - its steady value)"}

        t_in = float(t0[spans_in[0]]) if spans_in else 0.0
        t_out = float(t0[spans_out[0]]) if spans_out else 0.0
        parts = {
            "inertia_compensation_Nm": {
                "formula": "J(R) * a / R, a = speed_ratio * (line acceleration), m/s^2",
                "J_core_kg_m2": float(inertia[i]),
                **({"J_of_R": "J_core + wound_coefficient * (R^4 - core_radius^4)",
                    "wound_coefficient_kg_per_m2": 0.25 * k_rho, "core_radius_m": float(core[i])} if roll else {}),
                "speed_ratio": float(ratio[i]),
                "J_at_operating_point_kg_m2": J,
            },
            "friction_compensation_Nm": {"formula": "b_f * v / R, v = speed_ratio * line speed",
                                         "b_f_Nm_s_per_rad": float(friction[i]),
                                         "at_operating_point": float(friction[i]) * v / R},
            "tension_torque_Nm": {"formula": "(t_in - t_out) * R (web tension arriving minus leaving)",
                                  "t_in": steady(spans_in[0]) if spans_in else None,
                                  "t_out": steady(spans_out[0]) if spans_out else None,
                                  "at_operating_point": (t_in - t_out) * R},
        }
        wind = 0.0
        if roll_sign[i] != 0.0:
            wind = -float(roll_sign[i]) * c_h * eq.winding_factor(J, R, k_rho, jdot) * v * v / R
            parts["winding_term_Nm"] = {
                "formula": "-s * c_h * (J(R)/R^2 - j * k_rho * R^2) * v^2 / R "
                           "(the roll's kinematic term; s = -1 unwind, +1 rewind)",
                "s": float(roll_sign[i]), "c_h_m": c_h, "j": jdot, "k_rho_kg_per_m2": k_rho,
                "at_operating_point": wind,
            }
        total = parts["friction_compensation_Nm"]["at_operating_point"] + \
            parts["tension_torque_Nm"]["at_operating_point"] + wind
        rollers.append({
            "roller": r.name,
            "input": f"u_{r.name}",
            "radius": "measured R_" + r.name if roll else R,
            "radius_at_operating_point_m": R,
            "torque_gain_Nm_per_unit": float(gain[i]),
            **parts,
            "total_at_operating_point_Nm": total,
            "input_at_operating_point": total / float(gain[i]),
        })
    return {
        "enabled": bool(enabled),
        "note": ("input u_ff = (inertia + friction + tension + winding torques) / torque_gain; "
                 "the setpoints are the prefiltered ones for PI" if enabled else
                 "off: the steady inputs of the operating point are used"),
        "steady_inputs": {f"u_{line.rollers[int(i)].name}": float(u) for i, u in zip(driven, u0)},
        "rollers": rollers,
    }


def drive_parameters(ctrl: Controller, files: list[str]) -> dict[str, Any]:
    """The drive parameter list of ``ctrl`` as a mapping (written as YAML).

    Parameters
    ----------
    ctrl : Controller
        A PI or LQR controller.
    files : list of str
        The generated code files this list belongs to.

    Returns
    -------
    dict
        The controller, its line and fingerprint, the torque limits, the PI loops in drive
        units (PI only) and the feed-forward's named torques per driven roller.
    """
    doc: dict[str, Any] = {
        "controller": ctrl.name,
        "method": ctrl.settings.method.value,
        "line": ctrl.line.name,
        "line_fingerprint": fingerprint(ctrl.line),
        "tensionctl_version": __version__,
        "generated_code": files,
        "sample_time_s": ctrl.sample_time,
        "torque_limits_input_units": {n: float(x) for n, x in zip(ctrl.input_names, ctrl.limits)},
        "per_unit": "not given: the line file has no rated torque, rated speed or gear ratio per drive yet",
    }
    if isinstance(ctrl, PIController):
        doc["pi_loops"] = _pi_loops(ctrl)
    else:
        doc["lqr"] = {"note": "the gain matrices are in the generated code (K_<block>) and in the gain file",
                      "structure": ctrl.settings.structure.value,
                      "blocks": [b.name for b in ctrl.blocks]}
    doc["feedforward"] = _feedforward(ctrl)
    return doc
