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
  operating point;
* state space: the matrices the step runs (discretised at the sample time), their signal
  names, the operating point ``w`` is measured from and the states anti-windup may hold.

Motor side and per-unit.  A driven roller's ``gear_ratio`` ``N`` (motor revolutions per roller
revolution, default 1) is an ideal gearbox: roller torque = ``N`` × motor torque, motor speed =
``N`` × roller angular speed ``v / R``.  The controller's input ``u`` is the roller torque
over ``torque_gain`` ``η`` (torque = ``η u``).  So the speed loop's gain on the motor side is
``η kp R / N²`` N m per rad/s of motor speed error.  Where the line file gives the drive's
``rated_torque`` ``T_b`` (N m, motor side) and ``rated_speed`` ``ω_b`` (rad/s, motor side),
these are the per-unit bases:

* speed loop: ``Kp_pu = η kp R ω_b / (N² T_b)`` per-unit motor torque per per-unit motor speed
  error, ``Tn = kp/ki`` s (unchanged), ``Ki_pu = Kp_pu / Tn`` per s;
* tension loop: its output, a correction of the roller's surface speed, over the roller's
  surface speed at rated motor speed ``v_b = ω_b R / N``, its input over the tension whose torque
  on the roller is the rated motor torque ``F_b = N T_b / R``: ``Kp_pu = kp_t F_b / v_b``
  (``R`` the schedule radius: on a roll the bases change as it winds);
* torques (feed-forward parts, limits): roller torque over ``N T_b``; inputs ``u`` over
  ``u_b = N T_b / η``, the input that gives rated motor torque.

Without rated torque and speed the per-unit values are left out, with a note naming the keys
that would give them.  The LQR and state-space matrices are not scaled to per-unit (their
columns mix tensions, speeds and integrals of each); their limits and feed-forward are.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import equations as eq
from .._version import __version__
from ..design.base import Controller
from ..design.gains import fingerprint
from ..design.mpc import MPCController
from ..design.pi import PIController
from ..design.statespace import StateSpaceController
from ..line import Roller
from ..signals import motor_input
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
                "Kp_motor_Nm_per_rad_s": _fl(roller.torque_gain * kp * radii / roller.gear_ratio**2),
                "Kp_motor_note": "motor torque per motor-speed error: torque_gain * kp * R / gear_ratio^2 "
                                 f"(gear_ratio {roller.gear_ratio:g})",
                **({"ki_per_sample": _fl(ki * Ts)} if Ts else {}),
            },
        }
        if roller.rated:
            kp_pu = roller.torque_gain * kp * radii * roller.rated_speed / (roller.gear_ratio**2 * roller.rated_torque)
            entry["speed_loop"]["per_unit"] = {
                "Kp_pu": _fl(kp_pu),
                "Tn_s": _fl(kp / ki),
                "Ki_pu_per_s": _fl(kp_pu * ki / kp),
                "unit": "per-unit motor torque per per-unit motor speed error",
                "formula": "torque_gain * kp * R * rated_speed / (gear_ratio^2 * rated_torque)",
            }
        if z.tension is not None and z.carriage is not None:  # the dancer-position loop
            kpt = np.array([g.kp for g in z.tension])
            kit = np.array([g.ki for g in z.tension])
            entry["position_sensor"] = z.measured
            entry["position_loop"] = {
                "kp_m_s_per_m": _fl(kpt),
                "ki_m_s_per_m_s": _fl(kit),
                "Tn_s": _fl(kpt / kit),
                "output": "correction of the speed reference of the speed loop, m/s (holds the carriage at its "
                          "position setpoint; its load sets the tension)",
                **({"ki_per_sample": _fl(kit * Ts)} if Ts else {}),
            }
        elif z.tension is not None:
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
            if roller.rated:
                F_b = roller.gear_ratio * roller.rated_torque / radii
                v_b = roller.rated_speed * radii / roller.gear_ratio
                entry["tension_loop"]["per_unit"] = {
                    "Kp_pu": _fl(kpt * F_b / v_b),
                    "Tn_s": _fl(kpt / kit),
                    "Ki_pu_per_s": _fl(kit * F_b / v_b),
                    "unit": "per-unit surface-speed correction per per-unit tension error",
                    "tension_base_N": _fl(F_b),
                    "speed_base_m_s": _fl(v_b),
                    "bases": "tension: gear_ratio * rated_torque / R (its torque on the roller is the rated motor "
                             "torque); speed: rated_speed * R / gear_ratio (surface speed at rated motor speed); "
                             "R the schedule radius",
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
    # the span whose setpoint each zone's tensions follow; a zone holding its carriage follows its load
    setpoints = [line.spans[int(j)].name if int(j) >= 0 else None for j in setpoint]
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
            follows = setpoints[int(zone_of_span[j])]
            return {"span": line.spans[j].name, "steady_tension_N": float(t0[j]),
                    "follows_setpoint_of": follows,
                    "rule": "t = steady tension + (setpoint - its steady value)" if follows is not None
                    else "t = steady tension (the load of the carriage its zone holds sets it)"}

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

            "gear_ratio": float(r.gear_ratio),
        })
        if r.rated:
            base = r.gear_ratio * r.rated_torque  # roller torque at rated motor torque, N m
            rollers[-1]["per_unit"] = {
                "base": "roller torque over gear_ratio * rated_torque (motor torque over rated torque)",
                "torque_base_roller_Nm": base,
                "inertia_compensation_pu_per_m_s2": J * float(ratio[i]) / R / base,
                "inertia_compensation_note": "per m/s^2 of line acceleration, at the operating point's radius",
                "friction_compensation_pu": parts["friction_compensation_Nm"]["at_operating_point"] / base,
                "tension_torque_pu": parts["tension_torque_Nm"]["at_operating_point"] / base,
                **({"winding_term_pu": wind / base} if "winding_term_Nm" in parts else {}),
                "total_at_operating_point_pu": total / base,
            }
    return {
        "enabled": bool(enabled),
        "note": ("input u_ff = (inertia + friction + tension + winding torques) / torque_gain; "
                 "the setpoints are the prefiltered ones for PI" if enabled else
                 "off: the steady inputs of the operating point are used"),
        "steady_inputs": {f"u_{line.rollers[int(i)].name}": float(u) for i, u in zip(driven, u0)},
        "rollers": rollers,
    }


def _bases(ctrl: Controller) -> tuple[dict[str, Any], str]:
    """The per-unit bases of the driven rollers that have them, and the note on the others."""
    line = ctrl.line
    bases: dict[str, Any] = {}
    missing = []
    for k in line.driven:
        r: Roller = line.rollers[k]
        if not r.rated:
            missing.append(f"rollers[{k}] ({r.name})")
            continue
        bases[r.name] = {
            "rated_torque_Nm_motor": float(r.rated_torque),
            "rated_speed_rad_s_motor": float(r.rated_speed),
            "rated_speed_rpm": float(r.rated_speed) * 60.0 / (2.0 * np.pi),
            "gear_ratio": float(r.gear_ratio),
            "torque_base_roller_Nm": float(r.gear_ratio * r.rated_torque),
            "input_base": float(r.gear_ratio * r.rated_torque / r.torque_gain),
            "input_base_note": "the input u that gives rated motor torque: gear_ratio * rated_torque / torque_gain",
        }
    keys = "rated_torque (N m, motor side) and rated_speed (rad/s, motor side), and gear_ratio if geared"
    if not bases:
        note = (f"not given: no driven roller has a rated torque and speed; give {keys}, on the line file's "
                "driven rollers and rolls for per-unit values")
    elif missing:
        note = (f"given for {', '.join(bases)}; not for {', '.join(missing)}: give {keys} on those for theirs. "
                "Bases: motor rated torque and speed through the gear ratio")
    else:
        note = "given for every drive. Bases: motor rated torque and speed through the gear ratio"
    return bases, note


def _statespace(ctrl: StateSpaceController) -> dict[str, Any]:
    A, B, C, D = ctrl.discrete_matrices(ctrl.sample_time)
    doc: dict[str, Any] = {
        "law": "x[k+1] = A x[k] + B w[k]; u[k] = u_ff[k] + C x[k] + D w[k], clipped; w = [y - y_op; r - r_op]",
        "states": list(ctrl.state_names),
        "w": list(ctrl.measurement_names[:-2]) + list(ctrl.reference_names),
        "w_units": "N for t_ and r_t_, m/s for v_ and r_v",
        "u": list(ctrl.input_names),
        "u_units": "input (torque = torque_gain * u)",
        "continuous": bool(ctrl.continuous),
        **({"discretized": ctrl.method.value} if ctrl.continuous else {}),
        "A": _fl(A), "B": _fl(B), "C": _fl(C), "D": _fl(D),
        "matrices_note": "as the generated step runs them (SS_A .. SS_D, row by row), at the sample time",
    }
    if ctrl.continuous:
        doc["continuous_matrices"] = {"A": _fl(ctrl.A), "B": _fl(ctrl.B), "C": _fl(ctrl.C), "D": _fl(ctrl.D)}
    doc["operating_point"] = {"y_op": {n: float(v) for n, v in zip(ctrl.measurement_names[:-2], ctrl.y_op)},
                              "r_op": {n: float(v) for n, v in zip(ctrl.reference_names, ctrl.r_op)}}
    doc["anti_windup"] = {"holds": [n for n, h in zip(ctrl.state_names, ctrl.hold) if h],
                          "rule": "a state whose update would push a clipped input further is held"}
    return doc


def drive_parameters(ctrl: Controller, files: list[str]) -> dict[str, Any]:
    """The drive parameter list of ``ctrl`` as a mapping (written as YAML).

    Parameters
    ----------
    ctrl : Controller
        A PI, LQR, state-space or MPC controller.
    files : list of str
        The generated code files this list belongs to.

    Returns
    -------
    dict
        The controller, its line and fingerprint, the torque limits, the per-unit bases (where
        the line file rates the drives), the PI loops in drive units (PI), the matrices (state
        space) and the feed-forward's named torques per driven roller.
    """
    bases, note = _bases(ctrl)
    doc: dict[str, Any] = {
        "controller": ctrl.name,
        "method": ctrl.settings.method.value,
        "line": ctrl.line.name,
        "line_fingerprint": fingerprint(ctrl.line),
        "tensionctl_version": __version__,
        "generated_code": files,
        "sample_time_s": ctrl.sample_time,
        "torque_limits_input_units": {n: float(x) for n, x in zip(ctrl.input_names, ctrl.limits)},
        "per_unit": note,
    }
    if bases:
        doc["per_unit_bases"] = bases
        by_input = {motor_input(name): b["input_base"] for name, b in bases.items()}
        doc["torque_limits_pu"] = {n: float(x) / by_input[n] for n, x in zip(ctrl.input_names, ctrl.limits)
                                   if n in by_input}
    if isinstance(ctrl, MPCController):  # no feed-forward: its inputs are deviations from the steady ones
        st = ctrl.settings
        doc["mpc"] = {"note": "the condensed QP's matrices are in the generated code; the model is held at the "
                              "design radii",
                      "horizon": st.horizon, "design_radii_m": [float(r) for r in ctrl._built_radii],
                      "relinearise": st.relinearise, "disturbance_gain": st.disturbance_gain,
                      "steady_inputs": {n: float(u) for n, u in zip(ctrl.input_names, ctrl.u0)}}
        return doc
    if isinstance(ctrl, PIController):
        doc["pi_loops"] = _pi_loops(ctrl)
    elif isinstance(ctrl, StateSpaceController):
        doc["statespace"] = _statespace(ctrl)
    else:
        doc["lqr"] = {"note": "the gain matrices are in the generated code (K_<block>) and in the gain file",
                      "structure": ctrl.settings.structure.value,
                      "blocks": [b.name for b in ctrl.blocks]}
    doc["feedforward"] = _feedforward(ctrl)
    return doc
