"""Plotting a run (tensionctl.studies.plot_run, ``tensionctl plot``, ``simulate --plot``) and
showing a design file (tensionctl.studies.show, ``tensionctl show``).  The progress hooks of the
studies: tests/studies/test_progress_hooks.py."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from lines import FILM, build, cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli
from tensionctl.design import PISettings, design_controller
from tensionctl.errors import LineFileError
from tensionctl.studies.plot_run import draw_run, last_change, load_run, run_data
from tensionctl.verify import Scenario, Step, simulate

SHIPPED = Path(__file__).resolve().parents[2] / "designs" / "opp-film-4roll.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 0.4 s PI run of the film line: +0.7 N on s1 at 0.1 s, a torque limit on the lead roller,
    saved; and the torque gain of the unwind set to 2 N m per unit (in the metadata)."""
    line = build(FILM)
    ctrl = design_controller(PISettings(name="pi", schedule_points=1, torque_limits={"lead": 0.4}), line)
    res = simulate(line, ctrl, Scenario("small", 0.4, {"s1": (Step(0.1, 0.7),)}))
    res.meta["requirements"] = {"overshoot_pct": 30.0, "settling_time": 0.2, "settling_band_pct": 2.0}
    folder = tmp_path_factory.mktemp("run")
    res.save(folder)
    return res, folder


def test_load_run_reads_back_what_was_saved(run):
    res, folder = run
    got, mem = load_run(folder), run_data(res)
    assert list(got.signals) == list(res.signals) == list(mem.signals)
    for name in res.signals:
        np.testing.assert_array_equal(got.signals[name], res.signals[name])  # repr in the CSV: exact
    np.testing.assert_array_equal(got.time, res.time)
    assert got.units == mem.units and got.units["t_s1"] == "N" and got.units["time"] == "s"
    assert got.meta["inputs"] == json.loads(json.dumps(mem.meta["inputs"]))
    assert got.title == mem.title == "film-4roll / pi / small on the neo-hookean plant"
    for path in (folder / "run.csv", folder / "run.json"):  # either file names the run
        assert load_run(path).signals.keys() == got.signals.keys()


def test_last_change_of_a_step_and_of_a_ramp():
    t = np.arange(11) * 0.1
    step = np.where(t >= 0.3, 15.0, 14.0)
    c = last_change(t, step)
    assert (c.time, c.before, c.after, c.size) == (pytest.approx(0.3), 14.0, 15.0, 1.0)
    ramp = np.interp(t, [0.0, 0.2, 0.5, 1.0], [10.0, 10.0, 13.0, 13.0])
    c = last_change(t, ramp)
    assert c.time == pytest.approx(0.3) and (c.before, c.after) == (10.0, 13.0)  # from its first changed sample
    assert last_change(t, np.full_like(t, 14.0)) is None


def _axes(fig):
    return {ax.get_ylabel(): ax for ax in fig.axes}


def test_figure_draws_limits_bands_and_requirements_where_they_are(run):
    res, folder = run
    data = load_run(folder)
    fig = draw_run(data)
    axes = _axes(fig)
    assert set(axes) == {"tension (N)", "surface speed (m/s)", "roller torque (N m)", "roll radius (mm)"}
    shared = {ax.get_shared_x_axes().get_siblings(ax).__len__() for ax in fig.axes}
    assert shared == {4}  # one time axis
    # torque limits: +/- torque_gain * limit of each input, from the metadata
    levels = sorted({round(float(ln.get_ydata()[0]), 12) for ln in axes["roller torque (N m)"].get_lines()
                     if len(set(np.asarray(ln.get_ydata(), float))) == 1})
    want = sorted({round(s * i["torque_gain"] * i["limit"], 12) for i in data.meta["inputs"].values() for s in (1, -1)})
    assert set(want) <= set(levels)
    assert 0.4 in levels and -0.4 in levels
    # the overshoot limit: before + (1 + 30 %) x the step; the band: +/- 2 % of the step around the setpoint
    ax = axes["tension (N)"]
    labels = {h.get_label(): h for h in ax.collections}
    limit = labels["s1: overshoot limit 30 %"]
    (y,) = {float(seg[0][1]) for seg in limit.get_segments()}
    assert y == pytest.approx(14.0 + 0.7 * 1.3, rel=1e-12)
    band = labels["s1: ±2 % of the step (0.014 N)"]
    verts = band.get_paths()[0].vertices
    assert verts[:, 1].max() == pytest.approx(14.7 + 0.014, rel=1e-9)
    assert verts[:, 1].min() == pytest.approx(14.7 - 0.014, rel=1e-9)
    assert verts[:, 0].min() == pytest.approx(0.1, abs=1e-9)
    settle = [ln for ln in ax.get_lines() if ln.get_label() == "s1: settle by 0.3 s"]
    assert settle and float(settle[0].get_xdata()[0]) == pytest.approx(0.3)
    assert not any("s3:" in h.get_label() for h in ax.collections)  # s3 took no step: no band
    # a limit beyond 3x the peak torque is named in the legend with its ratio, not drawn
    far = {k: dict(v) for k, v in data.meta["inputs"].items()}
    far["u_lead"]["limit"] = 1e3
    ax = _axes(draw_run(dataclasses.replace(data, meta={**data.meta, "inputs": far})))["roller torque (N m)"]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert any(lb.startswith("lead limit ±1e+03 (off the axis: ") for lb in labels), labels
    assert not any(np.allclose(ln.get_ydata(), 1e3) for ln in ax.get_lines() if len(ln.get_ydata()))


def test_a_window_keeps_the_step_found_on_the_whole_run(run):
    _, folder = run
    data = load_run(folder)
    part = data.window(0.2, 0.35)
    assert part.time[0] >= 0.2 and part.time[-1] <= 0.35 and len(part.time) == len(part.signals["t_s1"])
    np.testing.assert_array_equal(part.signals["t_s1"], data.signals["t_s1"][(data.time >= 0.2) & (data.time <= 0.35)])
    fig = draw_run(data, 0.2, 0.35)  # the step at 0.1 s lies before the window: its band still shows
    ax = _axes(fig)["tension (N)"]
    assert any(c.get_label().startswith("s1: ±2 %") for c in ax.collections)
    assert ax.get_xlim() == (part.time[0], part.time[-1]) and fig._suptitle.get_text().endswith(f"{part.time[0]:g}-{part.time[-1]:g} s")
    with pytest.raises(ValueError, match=r"holds 0 sample\(s\) of the run \(0-0.4 s\)"):
        data.window(1.0, 2.0)


def test_a_run_written_before_units_and_inputs_still_plots(run, tmp_path):
    """A run.json without units, inputs or requirements (as written before issue 18): units from
    the signal names, the inputs in units of input without limits."""
    _, folder = run
    shutil.copy(folder / "run.csv", tmp_path / "run.csv")
    meta = json.loads((folder / "run.json").read_text())
    for key in ("units", "inputs", "requirements"):
        meta.pop(key, None)
    (tmp_path / "run.json").write_text(json.dumps(meta))
    data = load_run(tmp_path)
    assert data.units["v_lead"] == "m/s" and data.units["u_lead"] == "1"
    axes = _axes(draw_run(data))
    assert "motor input (1)" in axes and "roller torque (N m)" not in axes
    assert not axes["tension (N)"].collections[1:] or all("overshoot" not in c.get_label()
                                                          for c in axes["tension (N)"].collections)


def test_a_folder_of_several_runs_asks_for_one(run, tmp_path):
    _, folder = run
    for stem in ("default-pi", "default-lqr"):
        shutil.copy(folder / "run.csv", tmp_path / f"{stem}.csv")
        shutil.copy(folder / "run.json", tmp_path / f"{stem}.json")
    with pytest.raises(LineFileError, match=r"holds 2 runs \(default-lqr.csv, default-pi.csv\): give one"):
        load_run(tmp_path)
    assert load_run(tmp_path / "default-pi.csv").source.endswith("default-pi.csv")


def test_cli_plot_and_simulate_plot_write_figures(run, tmp_path):
    _, folder = run
    res = cli_runner().invoke(cli, ["plot", str(folder), "-o", str(tmp_path / "fig.png")])
    assert res.exit_code == 0, stderr_of(res)
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = cli_runner().invoke(cli, ["plot", str(folder / "run.csv")])  # default: next to the CSV
    assert res.exit_code == 0 and (folder / "run.png").exists(), stderr_of(res)
    out = tmp_path / "sim"
    res = cli_runner().invoke(cli, ["simulate", str(SHIPPED), "--controller", "lqr", "--scenario", "setpoint-step",
                                    "--duration", "1.2", "-o", str(out), "--plot"])
    assert res.exit_code == 0, stderr_of(res)
    assert (out / "run.png").exists() and f"wrote {out / 'run.png'}" in stdout_of(res)
    meta = json.loads((out / "run.json").read_text())
    assert meta["requirements"] == {"overshoot_pct": 30.0, "settling_time": 2.0, "settling_band_pct": 2.0}


def test_show_lists_the_file(tmp_path):
    res = cli_runner().invoke(cli, ["show", str(SHIPPED), "--format", "json"])
    assert res.exit_code == 0, stderr_of(res)
    doc = json.loads(stdout_of(res))
    raw = yaml.safe_load(SHIPPED.read_text())
    assert [c["name"] for c in doc["controllers"]] == [c["name"] for c in raw["controllers"]]
    assert [c["method"] for c in doc["controllers"]] == [c["method"] for c in raw["controllers"]]
    mpc = next(c for c in doc["controllers"] if c["name"] == "mpc")
    given = {k: v for k, v in next(c for c in raw["controllers"] if c["name"] == "mpc").items()
             if k not in ("name", "method", "material", "sample_time")}
    assert mpc["settings"] == given  # what the file sets, nothing else
    assert [z["name"] for z in doc["zones"]] == ["unwind", "lead", "rewind"]
    assert doc["zones"][0]["tension_N"] == 14.0 and doc["zones"][1]["setpoint_span"] is None
    assert doc["requirements"]["source"] == "file"
    assert doc["requirements"]["step"]["overshoot_pct"] == raw["requirements"]["step"]["overshoot_pct"]
    assert [s["name"] for s in doc["scenarios"]] == [s["name"] for s in raw["scenarios"]]
    text = cli_runner().invoke(cli, ["show", str(SHIPPED)])
    assert text.exit_code == 0
    for word in ("zones", "controllers", "requirements (from the file)", "scenarios", "noisy-step",
                 "input_rate_weight 1.0"):
        assert word in stdout_of(text), word
    raw["controllers"].append({"name": "ss", "method": "statespace", "sample_time": 0.001, "dt": None,
                               "states": ["I_s1"], "inputs": ["t_s1", "r_t_s1", "r_t_s3", "r_v"],
                               "outputs": ["u_unwind", "u_lead", "u_rewind"], "A": [[0.0]],
                               "B": [[-1.0, 1.0, 0.0, 0.0]], "C": [[-0.07], [0.0], [0.0]], "D": [[0.0] * 4] * 3})
    with_ss = tmp_path / "with-ss.yaml"  # matrices as their shapes, signal names spelled out
    with_ss.write_text(yaml.safe_dump(raw))
    out = cli_runner().invoke(cli, ["show", str(with_ss)])
    assert out.exit_code == 0, stderr_of(out)
    assert "A 1x1; B 1x4; C 3x1; D 3x4" in stdout_of(out) and "inputs [t_s1, r_t_s1, r_t_s3, r_v]" in \
        stdout_of(out), stdout_of(out)
    raw["controllers"].pop()
    line_only = tmp_path / "line.yaml"  # a line file: zones, no controllers, default requirements
    line_only.write_text(yaml.safe_dump({"line": raw["line"]}))
    out = cli_runner().invoke(cli, ["show", str(line_only)])
    assert out.exit_code == 0, stderr_of(out)
    assert "(none: a line file)" in stdout_of(out) and "defaults: the file sets none" in stdout_of(out)


def test_show_lists_a_load_cells_gain(tmp_path):
    """A load cell off its calibration (``spans[].load_cell_gain``) shows in the zones table and
    the JSON; a file whose cells all read 1 keeps its table as it was."""
    raw = yaml.safe_load(SHIPPED.read_text())
    plain = stdout_of(cli_runner().invoke(cli, ["show", str(SHIPPED)]))
    assert "load cell gain" not in plain
    span = next(s for s in raw["line"]["spans"] if s["name"] == "s1")
    span["load_cell_gain"] = 1.05
    path = tmp_path / "gain.yaml"
    path.write_text(yaml.safe_dump(raw))
    res = cli_runner().invoke(cli, ["show", str(path)])
    assert res.exit_code == 0, stderr_of(res)
    rows = stdout_of(res).splitlines()
    head = next(r for r in rows if "load cell gain" in r)
    unwind = next(r for r in rows[rows.index(head):] if r.split()[:1] == ["unwind"])
    assert unwind.split()[-1] == "1.05" and "s1" in unwind, unwind
    doc = json.loads(stdout_of(cli_runner().invoke(cli, ["show", str(path), "--format", "json"])))
    assert [z["load_cell_gain"] for z in doc["zones"]] == [1.05, None, 1.0]


def test_show_writes_a_requirement_section_as_its_keys():
    """``roll_change`` and ``eccentric_roll`` requirements read as the step's do (key value; ...),
    and a per-zone override's settings (``loops {pull: {speed_bandwidth 80.0}}``) too: no shipped
    file shows a Python dict."""
    designs = SHIPPED.parent
    for name, want in (("festoon-accumulator.yaml", "roll_change       tension_band_pct 2.0; stroke_margin 0.05"),
                       ("opp-film-dancer.yaml", "eccentric_roll    ripple_pct 1.0; scenario runout")):
        out = cli_runner().invoke(cli, ["show", str(designs / name)])
        assert out.exit_code == 0, stderr_of(out)
        text = stdout_of(out)
        assert want in text and "{'" not in text, text
    for path in sorted(designs.glob("*.yaml")):
        assert "{'" not in stdout_of(cli_runner().invoke(cli, ["show", str(path)])), path.name
