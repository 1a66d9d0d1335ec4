"""Plain-text tables and plain-data summaries of a line's parameters (no printing here)."""

from __future__ import annotations

from typing import Any, Sequence

from .line import Line
from .operating import OperatingPoint
from .scaling import ScaledParameters

__all__ = ["format_table", "params_text", "params_data"]


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A left/right aligned text table (numbers right-aligned)."""
    cells = [[_cell(c) for c in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]
    numeric = [all(isinstance(row[i], (int, float)) or row[i] is None for row in rows) for i in range(len(headers))]

    def line(items: Sequence[str]) -> str:
        return "  ".join(s.rjust(w) if num else s.ljust(w) for s, w, num in zip(items, widths, numeric)).rstrip()

    out = [line(headers), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells]
    return "\n".join(out)


def _zones_rows(line: Line) -> list[list[Any]]:
    rows = []
    for z in line.zones:
        rows.append(
            [
                z.name,
                z.kind.value,
                ", ".join(line.spans[j].name for j in z.spans) or "-",
                ", ".join(line.rollers[i].name for i in z.idlers) or "-",
                line.spans[z.setpoint_span].name if z.setpoint_span is not None
                else (f"x_{line.carriages[z.carriage].name} = {line.carriages[z.carriage].position:g} m"
                      if z.carriage is not None else "(speed)"),
            ]
        )
    return rows


def params_text(line: Line, op: OperatingPoint, sp: ScaledParameters | None, note: str | None = None) -> str:
    """The ``tensionctl params`` report as text."""
    parts = [
        f"line {line.name}: {line.n_rollers} rollers, {line.n_spans} spans, master {line.master}, "
        f"{line.web.material.value} web, {line.transport.value} transport, {line.roll_equation.value} roll "
        f"equation, {line.speed:g} m/s",
        "",
        "zones",
        format_table(["zone", "kind", "spans", "idlers", "setpoint"], _zones_rows(line)),
        "",
        "operating point: rollers",
        format_table(
            ["roller", "kind", "speed m/s", "input u", "inertia kg m2", "radius m"],
            [
                [r.name, r.kind.value, op.speed[r.name], op.torque.get(r.name), op.inertia[r.name], r.radius]
                for r in line.rollers
            ],
        ),
        "",
        "operating point: spans",
        format_table(
            ["span", "tension N", "stretch", "strain %"],
            [[s.name, op.tension[s.name], op.stretch[s.name], 100.0 * op.strain[s.name]] for s in line.spans],
        ),
    ]
    if line.carriages:
        parts += [
            "",
            "carriages (dancers, accumulators)",
            format_table(
                ["carriage", "spans", "mass kg", "preload N", "k N/m", "c N s/m", "g", "held at m", "rests at m"],
                [[c.name, ", ".join(c.spans), c.mass, c.preload, c.stiffness, c.damping, c.geometry,
                  "-" if c.position is None else c.position, op.position[c.name]] for c in line.carriages],
            ),
        ]
    if sp is not None:
        parts += [
            "",
            f"scaled parameters (t_ref = {sp.t_ref:g} N, v_ref = {sp.v_ref:g} m/s, "
            f"lambda_ref = {sp.lambda_ref:.9g} neo-hookean, {sp.lambda_ref_star:.9g} hookean)",
            format_table(
                ["span", "zone", "gamma s", "t~", "kappa_bar", "kappa_bar*", "rel. diff %"],
                [
                    [p.name, p.zone, p.gamma, p.t_tilde, p.kappa_bar, p.kappa_bar_star, 100.0 * p.relative_difference]
                    for p in sp.spans.values()
                ],
            ),
            "",
            format_table(
                ["roller", "zone", "tau s", "alpha", "Omega", "v~", "R~", "k", "psi", "xi", "phi s", "beta"],
                [
                    [p.name, p.zone, p.tau, p.alpha, p.omega, p.v_tilde, p.R_tilde, p.k, p.psi, p.xi, p.phi, p.beta]
                    for p in sp.rollers.values()
                ],
            ),
        ]
        if sp.carriages:
            parts += [
                "",
                format_table(
                    ["carriage", "zone", "omega_n rad/s", "f_n Hz", "zeta", "omega_n L/v", "sigma 1/s"],
                    [[p.name, p.zone, p.omega_n, p.omega_n / (2 * 3.141592653589793), p.zeta, p.transport_ratio,
                      p.sigma] for p in sp.carriages.values()],
                ),
            ]
    if note:
        parts += ["", note]
    return "\n".join(parts)


def params_data(line: Line, op: OperatingPoint, sp: ScaledParameters | None, note: str | None = None) -> dict[str, Any]:
    """The ``tensionctl params`` report as plain data (for JSON)."""
    data: dict[str, Any] = {
        "line": line.name,
        "master": line.master,
        "zones": [
            {
                "name": z.name,
                "kind": z.kind.value,
                "roller": line.rollers[z.roller].name,
                "spans": [line.spans[j].name for j in z.spans],
                "idlers": [line.rollers[i].name for i in z.idlers],
                "setpoint_span": line.spans[z.setpoint_span].name if z.setpoint_span is not None else None,
                **({"carriage": line.carriages[z.carriage].name} if z.carriage is not None else {}),
            }
            for z in line.zones
        ],
        "operating_point": op.as_dict(),
        "scaled": None,
    }
    if sp is not None:
        data["scaled"] = {
            "t_ref": sp.t_ref,
            "v_ref": sp.v_ref,
            "lambda_ref": sp.lambda_ref,
            "lambda_ref_star": sp.lambda_ref_star,
            "spans": {
                k: {**vars(p), "relative_difference": p.relative_difference} for k, p in sp.spans.items()
            },
            "rollers": {k: dict(vars(p)) for k, p in sp.rollers.items()},
            **({"carriages": {k: dict(vars(p)) for k, p in sp.carriages.items()}} if sp.carriages else {}),
        }
    if note:
        data["note"] = note
    return data
