"""The example designs in ``designs/``: they load, ``tensionctl params`` reports on them, the
nonlinear plant is at rest at their operating point, and each has the character it claims."""

from __future__ import annotations

import json
from pathlib import Path

import click.testing
import numpy as np
import pytest

import tensionctl
from tensionctl.cli import cli
from tensionctl.signals import SignalKind

DESIGN_DIR = Path(__file__).parent.parent / "designs"
DESIGNS = sorted(Path(__file__).parent.parent.glob("designs/*.yaml"))
MATERIALS = ("neo-hookean", "hookean")
TRANSPORTS = ("kinematic", "mass-balance")

# Relative size of a torque error the equilibrium check must see.
TORQUE_ERROR = 1e-6


def _ids(paths: list[Path]) -> list[str]:
    return [p.stem for p in paths]


def test_designs_found() -> None:
    assert len(DESIGNS) >= 4, f"expected at least 4 design files in {DESIGN_DIR}, found {len(DESIGNS)}"


@pytest.mark.parametrize("path", DESIGNS, ids=_ids(DESIGNS))
def test_design_loads(path: Path) -> None:
    line = tensionctl.load_line(path)
    assert isinstance(line, tensionctl.Line)
    assert all(r.friction > 0 for r in line.rollers), "the paper's scaling divides by friction"
    tensionctl.scaled_parameters(line)  # has a scaled form


@pytest.mark.parametrize("path", DESIGNS, ids=_ids(DESIGNS))
def test_params_cli(path: Path) -> None:
    runner = click.testing.CliRunner()
    table = runner.invoke(cli, ["params", str(path)])
    assert table.exit_code == 0, table.output
    assert "operating point" in table.output
    result = runner.invoke(cli, ["params", str(path), "--format", "json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["line"] == tensionctl.load_line(path).name
    assert data["scaled"] is not None


def _tolerances(plant: tensionctl.NonlinearPlant) -> np.ndarray:
    """Residual tolerance of each state row except the two roll-radius rates.

    Speed rows: ``1e-9 * v_max * b_i / J_i``.  ``b_i v / J_i`` is the deceleration the
    bearing friction alone gives roller i (1 / its time constant J/b_f, times the speed), the
    smallest torque any roller here must balance; a residual 1e-9 of it would take longer
    than 1e9 time constants to move the roller noticeably.  Per roller rather than with the
    line's smallest time constant, so that a heavy unwind roll is held to its own scale (a
    single line-wide tolerance would be up to ~1e3 too loose for it).  The round-off floor of
    the row is about eps * (largest torque term t R^2) / J plus the tension round trip
    ``tension(stretch(t))`` (about 1e-16/strain relative, MODEL.md); both are at least 10x
    below this tolerance for the designs here.  A 1e-6 relative torque error moves row i by
    ``1e-6 |u_i| eta_i R_i / J_i``, at least ~1e3x this tolerance whenever |u_i| R_i is not
    small against b_i v: :func:`test_equilibrium` checks that this is so.

    Stretch rows: ``1e-12 * v_max / L_min``.  ``v/L`` is the inverse transit time of the
    shortest span; a stretch drift of 1e-12 per transit is far below any strain here (the
    smallest is ~5e-4), yet well above the round-off of ``λ (v_{j+1} - v_j λ_j/λ_{j-1}) / L``
    (about eps * v / L, 2e-16 * v / L).
    """
    op = plant.operating_point
    line = plant.line
    v_max = max(op.speed.values())
    b = np.array([r.friction for r in line.rollers])
    J = np.array([op.inertia[r.name] for r in line.rollers])
    L_min = min(s.length for s in line.spans)
    tol = [1e-9 * v_max * b / J, np.full(line.n_spans, 1e-12 * v_max / L_min)]
    return np.concatenate(tol)


def _at_rest_rows(plant: tensionctl.NonlinearPlant) -> tuple[np.ndarray, np.ndarray]:
    """The state rows that are at rest in steady transport (all but the roll-radius rates) and
    their tolerances: :func:`_tolerances` for speeds and stretches, then per carriage 0 for
    ``ẋ`` (exactly 0) and ``1e-12 F0/m`` for ``ẍ`` (its load's acceleration; the load balances
    the spans' tensions to the operating point's root-finding tolerance)."""
    rows = [k for k, s in enumerate(plant.layout.signals) if s.kind is not SignalKind.RADIUS]
    tol = list(_tolerances(plant))
    line = plant.line
    tol += [0.0] * len(line.carriages)
    tol += [1e-12 * c.preload / c.mass for c in line.carriages]
    return np.array(rows), np.array(tol)


@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("material", MATERIALS)
@pytest.mark.parametrize("path", DESIGNS, ids=_ids(DESIGNS))
def test_equilibrium(path: Path, material: str, transport: str) -> None:
    line = tensionctl.load_line(path)
    p = tensionctl.NonlinearPlant(line, material=material, transport=transport)
    tol = _tolerances(p)
    n_r = line.n_rollers

    rows, tol = _at_rest_rows(p)  # the roll radius rates are non-zero in steady transport
    f = p.rhs(0.0, p.x0, p.u0)
    residual = f[rows]
    bad = np.abs(residual) > tol
    assert not bad.any(), (
        f"{path.stem} ({material}, {transport}) not at rest: "
        + ", ".join(f"{p.state_names[rows[i]]}={residual[i]:.3g} (tol {tol[i]:.2g})" for i in np.flatnonzero(bad))
        + f"; residual vector {residual!r}"
    )

    # The tolerance is tight enough to see a 1e-6 relative error on any one input torque.
    for k, i in enumerate(line.driven):
        u = p.u0.copy()
        assert u[k] != 0.0, f"{p.input_names[k]} is zero at the operating point: a relative error means nothing"
        u[k] *= 1.0 + TORQUE_ERROR
        g = p.rhs(0.0, p.x0, u)[rows]
        assert abs(g[i]) > 100.0 * tol[i], (
            f"{path.stem} ({material}, {transport}): a {TORQUE_ERROR:g} relative error on {p.input_names[k]} "
            f"gives only {g[i]:.3g} on {p.state_names[i]} (tol {tol[i]:.2g}): the tolerance is too loose"
        )

    # Likewise the stretch rows see a 1e-9 relative speed error on the master roller.
    m = line.master_index
    x = p.x0.copy()
    x[m] *= 1.0 + 1e-9
    g = p.rhs(0.0, x, p.u0)[rows]
    stretch = slice(n_r, n_r + line.n_spans)  # the stretch rows (rows keeps the layout's order)
    assert np.max(np.abs(g[stretch]) / tol[stretch]) > 100.0


def test_nonwoven_is_large_strain() -> None:
    line = tensionctl.load_line(DESIGN_DIR / "nonwoven-large-strain.yaml")
    assert line.web.material is tensionctl.MaterialKind.NEO_HOOKEAN
    assert any(z.kind is tensionctl.ZoneKind.PROCESS for z in line.zones)
    strain = tensionctl.operating_point(line).strain
    assert all(0.3 <= e <= 1.0 for e in strain.values()), dict(strain)


def test_opp_is_small_strain() -> None:
    line = tensionctl.load_line(DESIGN_DIR / "opp-film-4roll.yaml")
    strain = tensionctl.operating_point(line).strain
    assert all(0.0 < e < 0.01 for e in strain.values()), dict(strain)


def test_winder_radius_range() -> None:
    line = tensionctl.load_line(DESIGN_DIR / "winder-3motor.yaml")
    unwind, rewind = line.rollers[0], line.rollers[-1]
    assert unwind.full_radius / unwind.core_radius >= 2.5
    assert unwind.radius / unwind.core_radius >= 2.5  # starts full
    assert rewind.radius / rewind.core_radius < 1.25  # starts near its core
    assert [r.kind for r in line.rollers].count(tensionctl.RollerKind.DRIVEN) == 1  # three motors


def test_process_line_shape() -> None:
    line = tensionctl.load_line(DESIGN_DIR / "process-line-6span.yaml")
    assert line.n_spans >= 6
    assert line.transport is tensionctl.Transport.MASS_BALANCE
    assert sum(z.kind is tensionctl.ZoneKind.PROCESS for z in line.zones) == 2
    assert any(r.kind is tensionctl.RollerKind.IDLE for r in line.rollers)
