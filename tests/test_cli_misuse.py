"""The command line against misuse: every command, every option, bad output paths, bad figure
formats, non-finite and out-of-range numbers, unknown controllers, runs beyond the simulator's
caps and design sections that cannot be met.

Each case is one command line with a fragment its standard error must hold; every one must
exit with status 2, print nothing on standard output, write no output and show no traceback.
Usage errors (a bad option) come out as click's usage message (``Error: Invalid value for
...``); file errors as one line, ``error: FILE: FIELD.PATH: problem``.  Almost every case fails
before anything is designed or simulated: the options are checked first.  A last test runs
each command on a shipped design with numpy's RuntimeWarnings turned into errors.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Any

import pytest
import yaml

from lines import cli_runner, stderr_of, stdout_of
from tensionctl.cli import cli

DESIGNS = Path(__file__).resolve().parents[1] / "designs"
SHIPPED = DESIGNS / "opp-film-4roll.yaml"  # controllers pi, pi-hookean, lqr, mpc
EXIT_BAD_INPUT = 2
USAGE, FILE_ERROR = "usage", "file"


def _design(base: Path, name: str, change) -> Path:
    data = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))
    change(data)
    path = base / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _set(key: str, value: Any):
    def change(data: dict) -> None:
        data[key] = copy.deepcopy(value)
    return change


def _no_friction(data: dict) -> None:
    for r in data["line"]["rollers"]:
        r["friction"] = 0.0


def _light_idler(data: dict) -> None:
    data["line"]["rollers"][1]["inertia"] = 1.0e-9


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Input files and paths the cases refer to as ``{NAME}``."""
    base = tmp_path_factory.mktemp("misuse-inputs")
    plain_file = base / "plain.txt"
    plain_file.write_text("not a folder\n", encoding="utf-8")
    empty = base / "empty"
    empty.mkdir()
    files = {
        # a PI crossover above the Nyquist frequency: refused before any model is built
        "NYQUIST": _design(base, "nyquist", _set("controllers", [
            {"name": "fast", "method": "pi", "speed_bandwidth": 1.0e5, "sample_time": 0.001}])),
        # a zone override of the same
        "NYQUIST_LOOP": _design(base, "nyquist-loop", _set("controllers", [
            {"name": "pi", "method": "pi"}, {"name": "lqr", "method": "lqr"},
            {"name": "zoned", "method": "pi", "loops": {"rewind": {"speed_bandwidth": 5.0e4}}}])),
        # a torque limit below the unwind's steady brake torque (about 0.97 N m)
        "TORQUE": _design(base, "torque", _set("controllers", [
            {"name": "weak", "method": "lqr", "torque_limits": {"unwind": 0.1}}])),
        "NO_CONTROLLERS": _design(base, "no-controllers", _set("controllers", [])),
        "NO_FRICTION": _design(base, "no-friction", _no_friction),
        # an idler of 1e-9 kg m² (the least a line file takes): its speed mode needs about 250 RK4
        # steps per 1 ms sample
        "STIFF": _design(base, "stiff", _light_idler),
        "SCENARIO_LONG": _design(base, "scenario-long", _set("scenarios", [
            {"name": "long", "duration": 1.0e5}])),
        "SCENARIO_HUGE": _design(base, "scenario-huge", _set("scenarios", [
            {"name": "huge", "duration": 1.0e12}])),
        "SCENARIO_NAN": _design(base, "scenario-nan", _set("scenarios", [
            {"name": "never", "duration": float("nan")}])),
        # the shipped design with a Monte Carlo uncertainty section (tensionctl sweep), and a bad one
        "UNC": _design(base, "uncertain", _set("uncertainty", {"speed": {"relative": 0.2}})),
        "UNC_BAD": _design(base, "uncertain-bad", _set("uncertainty", {"web": {"youngs_modulus": {"relative": 1.5}}})),
    }
    runs = {"RUN": "time,t_s1,r_t_s1\n0.0,14.0,14.0\n0.001,14.0,14.0\n",  # a run as simulate -o writes one
            "BAD_RUN": "time,t_s1\n0.0,14.0\n0.001,fourteen\n",
            "ODD_RUN": "time,t_s1,torque\n0.0,14.0,1.0\n0.001,14.0,1.0\n"}
    for key, text in runs.items():
        (base / key).mkdir()
        (base / key / "run.csv").write_text(text, encoding="utf-8")
        (base / key / "run.json").write_text("{}\n", encoding="utf-8")
    (base / "lone.csv").write_text(runs["RUN"], encoding="utf-8")
    return {"D": str(SHIPPED), "FILE": str(plain_file), "EMPTY": str(empty),
            "MISSING": str(base / "missing.yaml"), **{k: str(v) for k, v in files.items()},
            **{k: str(base / k) for k in runs}, "LONE": str(base / "lone.csv"), "LONE_JSON": str(base / "lone.json")}


NYQ = "controllers[0].speed_bandwidth: controller 'fast': zone 'unwind': crossover 100000 rad/s is above the Nyquist"

# (id, command line, expected stderr fragment, kind); {O} is an empty output folder per case
CASES: list[tuple[str, str, str, str]] = [
    # -------------------------------------------------------------- the group
    ("unknown_command", "frobnicate", "No such command 'frobnicate'", USAGE),
    ("unknown_group_option", "--turbo params {D}", "No such option", USAGE),
    # -------------------------------------------------------------- params
    ("params_no_file", "params", "Missing argument 'FILE'", USAGE),
    ("params_t_ref_nan", "params {D} --t-ref nan", "'nan' is not a finite number", USAGE),
    ("params_t_ref_inf", "params {D} --t-ref inf", "'inf' is not a finite number", USAGE),
    ("params_t_ref_minus_inf", "params {D} --t-ref -inf", "'-inf' is not a finite number", USAGE),
    ("params_t_ref_zero", "params {D} --t-ref 0", "Invalid value for '--t-ref': 0.0 is not in the range", USAGE),
    ("params_t_ref_negative", "params {D} --t-ref -14", "is not in the range", USAGE),
    ("params_t_ref_tiny", "params {D} --t-ref 1e-300", "is not in the range 1e-06<=x", USAGE),
    ("params_t_ref_huge", "params {D} --t-ref 1e300", "is not in the range", USAGE),
    ("params_t_ref_text", "params {D} --t-ref fourteen", "'fourteen' is not a valid float", USAGE),
    ("params_v_ref_nan", "params {D} --v-ref nan", "Invalid value for '--v-ref': 'nan' is not a finite number", USAGE),
    ("params_v_ref_inf", "params {D} --v-ref inf", "'inf' is not a finite number", USAGE),
    ("params_v_ref_zero", "params {D} --v-ref 0", "is not in the range", USAGE),
    ("params_v_ref_huge", "params {D} --v-ref 1e9", "is not in the range", USAGE),
    ("params_format", "params {D} --format xml", "'xml' is not one of 'table', 'json'", USAGE),
    ("params_missing_file", "params {MISSING}", "{MISSING}: no such file", FILE_ERROR),
    # -------------------------------------------------------------- validate
    ("validate_no_files", "validate", "Missing argument 'FILES...'", USAGE),
    ("validate_scenario_nan", "validate {SCENARIO_NAN}", "{SCENARIO_NAN}: scenarios[0].duration: must be finite",
     FILE_ERROR),
    ("validate_scenario_huge", "validate {SCENARIO_HUGE}", "{SCENARIO_HUGE}: scenarios[0].duration: must be at most",
     FILE_ERROR),
    # -------------------------------------------------------------- linearize
    ("linearize_form", "linearize {D} --form paper", "Invalid value for '--form': 'paper' is not one of", USAGE),
    ("linearize_material", "linearize {D} --material rubber", "'rubber' is not one of", USAGE),
    ("linearize_format", "linearize {D} --format pdf", "'pdf' is not one of", USAGE),
    ("linearize_mat_without_output", "linearize {D} --format mat", "--format mat writes a binary file", USAGE),
    ("linearize_radius_no_equals", "linearize {D} --radius unwind", "expected ROLL=RADIUS in m", USAGE),
    ("linearize_radius_no_roll", "linearize {D} --radius =0.05", "expected ROLL=RADIUS in m", USAGE),
    ("linearize_radius_text", "linearize {D} --radius unwind=big", "expected ROLL=RADIUS in m", USAGE),
    ("linearize_radius_nan", "linearize {D} --radius unwind=nan",
     "the radius of 'unwind' must be a positive finite", USAGE),
    ("linearize_radius_inf", "linearize {D} --radius unwind=inf", "must be a positive finite number of m", USAGE),
    ("linearize_radius_zero", "linearize {D} --radius unwind=0", "must be a positive finite number of m", USAGE),
    ("linearize_radius_negative", "linearize {D} --radius rewind=-0.05",
     "must be a positive finite number of m", USAGE),
    ("linearize_radius_twice", "linearize {D} --radius unwind=0.05 --radius unwind=0.06",
     "roll 'unwind' is given twice", USAGE),
    ("linearize_radius_unknown_roll", "linearize {D} --radius ghost=0.05", "has no roller 'ghost'", USAGE),
    ("linearize_radius_idler", "linearize {D} --radius idler1=0.025", "only the unwind and rewind rolls", USAGE),
    ("linearize_radius_beyond_full", "linearize {D} --radius unwind=5", "outside [core", USAGE),
    ("linearize_output_missing_folder", "linearize {D} --format json -o {O}/no/such/m.json", "does not exist", USAGE),
    ("linearize_output_under_a_file", "linearize {D} --format json -o {FILE}/m.json", "is a file, not a folder", USAGE),
    ("linearize_output_is_a_folder", "linearize {D} --format json -o {O}", "is a directory", USAGE),
    ("linearize_output_empty", "linearize {D} -o ''", "is a folder; give a file name", USAGE),
    ("linearize_seed_no_friction", "linearize {NO_FRICTION} --form seed", "{NO_FRICTION}: line ", FILE_ERROR),
    # -------------------------------------------------------------- compare
    ("compare_material", "compare {D} --material steel", "'steel' is not one of", USAGE),
    ("compare_transport", "compare {D} --transport teleport", "'teleport' is not one of", USAGE),
    ("compare_format", "compare {D} --format yaml", "'yaml' is not one of 'table', 'json'", USAGE),
    ("compare_no_friction", "compare {NO_FRICTION}", "zero bearing friction", FILE_ERROR),
    # -------------------------------------------------------------- kappa
    ("kappa_strain_max_inf", "kappa --strain-max inf",
     "Invalid value for '--strain-max': 'inf' is not a finite", USAGE),
    ("kappa_strain_max_nan", "kappa --strain-max nan", "'nan' is not a finite number", USAGE),
    ("kappa_strain_min_nan", "kappa --strain-min nan", "Invalid value for '--strain-min': 'nan'", USAGE),
    ("kappa_strain_min_zero", "kappa --strain-min 0", "is not in the range 1e-08<=x<=10", USAGE),
    ("kappa_strain_min_negative", "kappa --strain-min -0.1", "is not in the range", USAGE),
    ("kappa_strain_max_huge", "kappa --strain-max 1e3", "is not in the range", USAGE),
    ("kappa_strain_min_above_max", "kappa --strain-min 0.5 --strain-max 0.1", "must be below --strain-max", USAGE),
    ("kappa_strain_min_equals_max", "kappa --strain-min 0.1 --strain-max 0.1", "must be below --strain-max", USAGE),
    ("kappa_points_one", "kappa -n 1", "is not in the range 2<=x<=10000", USAGE),
    ("kappa_points_huge", "kappa -n 100000000", "is not in the range 2<=x<=10000", USAGE),
    ("kappa_points_negative", "kappa --points -5", "is not in the range", USAGE),
    ("kappa_points_fraction", "kappa -n 2.5", "'2.5' is not a valid integer", USAGE),
    ("kappa_format", "kappa --format csv", "'csv' is not one of", USAGE),
    ("kappa_figure_unknown_format", "kappa -o {O}/k.xyz", "'.xyz' is not one matplotlib writes here", USAGE),
    ("kappa_figure_no_extension", "kappa -o {O}/kappa", "no extension is not one matplotlib writes", USAGE),
    ("kappa_figure_missing_folder", "kappa -o {O}/no/k.png", "does not exist", USAGE),
    ("kappa_figure_under_a_file", "kappa -o {FILE}/k.png", "is a file, not a folder", USAGE),
    ("kappa_figure_is_a_folder", "kappa -o {O}", "is a directory", USAGE),
    # -------------------------------------------------------------- design
    ("design_no_output", "design {D}", "Missing option '-o' / '--output'", USAGE),
    ("design_output_missing_folder", "design {D} -o {O}/no/g.yaml", "its folder '{O}/no' does not exist", USAGE),
    ("design_output_under_a_file", "design {D} -o {FILE}/g.yaml", "is a file, not a folder", USAGE),
    ("design_output_is_a_folder", "design {D} -o {O}", "is a directory", USAGE),
    ("design_unknown_controller", "design {D} --controller nope -o {O}/g.yaml",
     "no controller 'nope' in {D}; controllers: pi, pi-hookean, lqr, mpc", USAGE),
    ("design_one_unknown_among_known", "design {D} --controller pi --controller nope -o {O}/g.yaml",
     "no controller 'nope'", USAGE),
    ("design_two_unknown", "design {D} --controller a --controller b -o {O}/g.yaml", "no controllers 'a', 'b'", USAGE),
    ("design_no_controllers", "design {NO_CONTROLLERS} -o {O}/g.yaml",
     "{NO_CONTROLLERS}: controllers: the design file has no controllers to design", FILE_ERROR),
    ("design_nyquist", "design {NYQUIST} -o {O}/g.yaml", "{NYQUIST}: " + NYQ, FILE_ERROR),
    ("design_nyquist_zone_override", "design {NYQUIST_LOOP} --controller zoned -o {O}/g.yaml",
     "{NYQUIST_LOOP}: controllers[2].loops.rewind.speed_bandwidth: controller 'zoned': zone 'rewind'", FILE_ERROR),
    ("design_torque_limit", "design {TORQUE} -o {O}/g.yaml",
     "{TORQUE}: controllers[0].torque_limits.unwind: controller 'weak': torque limit 0.1 of u_unwind", FILE_ERROR),
    ("design_missing_file", "design {MISSING} -o {O}/g.yaml", "{MISSING}: no such file", FILE_ERROR),
    # -------------------------------------------------------------- simulate
    ("simulate_no_controller", "simulate {D}", "Missing option '--controller'", USAGE),
    ("simulate_unknown_controller", "simulate {D} --controller nope",
     "no controller 'nope' in {D}; controllers:", USAGE),
    ("simulate_duration_nan", "simulate {D} --controller pi --duration nan", "'nan' is not a finite number", USAGE),
    ("simulate_duration_inf", "simulate {D} --controller pi --duration inf", "'inf' is not a finite number", USAGE),
    ("simulate_duration_huge", "simulate {D} --controller pi --duration 1e12",
     "is not in the range 0<x<=100000", USAGE),
    ("simulate_duration_zero", "simulate {D} --controller pi --duration 0", "is not in the range", USAGE),
    ("simulate_duration_negative", "simulate {D} --controller pi --duration -3", "is not in the range", USAGE),
    ("simulate_beyond_sample_cap", "simulate {D} --controller pi --duration 1e5",
     "{D}: scenario 'default' needs 1e+08 controller samples", FILE_ERROR),
    ("simulate_beyond_step_cap", "simulate {STIFF} --controller pi --scenario noisy-step --max-steps 100000",
     "{STIFF}: scenarios[0]: scenario 'noisy-step' needs", FILE_ERROR),
    ("simulate_mpc_beyond_python_cap", "simulate {D} --controller mpc --duration 2e4", "a tenth of max_steps 1e+06",
     FILE_ERROR),
    ("simulate_file_scenario_beyond_cap", "simulate {SCENARIO_LONG} --controller pi --scenario long",
     "{SCENARIO_LONG}: scenarios[0]: scenario 'long' needs", FILE_ERROR),
    ("simulate_file_scenario_huge", "simulate {SCENARIO_HUGE} --controller pi --scenario huge",
     "{SCENARIO_HUGE}: scenarios[0].duration: must be at most 100000", FILE_ERROR),
    ("simulate_max_steps_zero", "simulate {D} --controller pi --max-steps 0", "is not in the range", USAGE),
    ("simulate_max_steps_text", "simulate {D} --controller pi --max-steps lots",
     "'lots' is not a valid integer", USAGE),
    ("simulate_unknown_scenario", "simulate {D} --controller pi --scenario nope", "unknown scenario 'nope'; known:",
     USAGE),
    ("simulate_material", "simulate {D} --controller pi --material rubber", "'rubber' is not one of", USAGE),
    ("simulate_engine", "simulate {D} --controller pi --engine turbo", "'turbo' is not one of", USAGE),
    ("simulate_mpc_compiled", "simulate {D} --controller mpc --engine compiled", "has no compiled step", USAGE),
    ("simulate_output_is_a_file", "simulate {D} --controller pi -o {FILE}", "is a file", USAGE),
    ("simulate_output_under_a_file", "simulate {D} --controller pi -o {FILE}/run",
     "its parent folder '{FILE}' is a file, not a folder", USAGE),
    ("simulate_missing_gains", "simulate {D} --controller pi --gains {MISSING}", "{MISSING}: no such file", FILE_ERROR),
    ("simulate_nyquist", "simulate {NYQUIST} --controller fast --duration 1", "{NYQUIST}: " + NYQ, FILE_ERROR),
    ("simulate_plot_format", "simulate {D} --controller pi --plot {O}/run.xyz", "'.xyz' is not one matplotlib writes",
     USAGE),
    ("simulate_plot_missing_folder", "simulate {D} --controller pi --plot {O}/no/run.png", "does not exist", USAGE),
    # -------------------------------------------------------------- plot
    ("plot_no_run", "plot", "Missing argument 'RUN'", USAGE),
    ("plot_missing_run", "plot {MISSING}", "{MISSING}: no such file or folder", FILE_ERROR),
    ("plot_not_a_run_folder", "plot {EMPTY}", "{EMPTY}: not a run folder: it holds no run.csv and run.json",
     FILE_ERROR),
    ("plot_not_a_run_file", "plot {FILE}", "{FILE}: not a run: give the folder", FILE_ERROR),
    ("plot_csv_without_json", "plot {LONE}", "{LONE_JSON}: missing: a run is lone.csv and lone.json", FILE_ERROR),
    ("plot_bad_value", "plot {BAD_RUN}", "{BAD_RUN}/run.csv: row 3: 'fourteen' is not a number", FILE_ERROR),
    ("plot_bad_column", "plot {ODD_RUN}", "{ODD_RUN}/run.csv: row 1: column 'torque' is not a signal name",
     FILE_ERROR),
    ("plot_format", "plot {RUN} -o {O}/run.xyz", "'.xyz' is not one matplotlib writes", USAGE),
    ("plot_output_missing_folder", "plot {RUN} -o {O}/no/run.png", "does not exist", USAGE),
    ("plot_start_nan", "plot {RUN} --start nan", "'nan' is not a finite number", USAGE),
    ("plot_end_negative", "plot {RUN} --end -1", "is not in the range", USAGE),
    ("plot_start_after_end", "plot {RUN} --start 2 --end 1", "Invalid value for --start: must be below --end",
     USAGE),
    ("plot_empty_window", "plot {RUN} --start 5", "holds 0 sample(s) of the run (0-0.001 s)", USAGE),
    # -------------------------------------------------------------- show
    ("show_no_file", "show", "Missing argument 'FILE'", USAGE),
    ("show_missing_file", "show {MISSING}", "{MISSING}: no such file", FILE_ERROR),
    ("show_format", "show {D} --format xml", "'xml' is not one of 'table', 'json'", USAGE),
    ("show_scenario_nan", "show {SCENARIO_NAN}", "{SCENARIO_NAN}: scenarios[0].duration: must be finite", FILE_ERROR),
    # -------------------------------------------------------------- sweep (Monte Carlo)
    ("sweep_no_controller", "sweep {UNC} -o {O}/s", "Missing option '--controller'", USAGE),
    ("sweep_no_output", "sweep {UNC} --controller pi", "Missing option '-o'", USAGE),
    ("sweep_unknown_controller", "sweep {UNC} --controller nope -o {O}/s", "{UNC}: controllers: no controller 'nope'",
     FILE_ERROR),
    ("sweep_no_uncertainty", "sweep {D} --controller pi -o {O}/s",
     "{D}: uncertainty: the design file has no uncertainty section", FILE_ERROR),
    ("sweep_bad_uncertainty", "sweep {UNC_BAD} --controller pi -o {O}/s",
     "{UNC_BAD}: uncertainty.web.youngs_modulus: reaches", FILE_ERROR),
    ("sweep_unknown_scenario", "sweep {UNC} --controller pi --scenario nope -o {O}/s",
     "{UNC}: scenario: unknown scenario 'nope'", FILE_ERROR),
    ("sweep_samples_zero", "sweep {UNC} --controller pi --samples 0 -o {O}/s", "is not in the range 1<=x", USAGE),
    ("sweep_samples_text", "sweep {UNC} --controller pi --samples many -o {O}/s", "'many' is not a valid integer",
     USAGE),
    ("sweep_samples_huge", "sweep {UNC} --controller pi --samples 1e9 -o {O}/s", "'1e9' is not a valid integer",
     USAGE),
    ("sweep_seed_negative", "sweep {UNC} --controller pi --seed -1 -o {O}/s", "is not in the range 0<=x", USAGE),
    ("sweep_duration_nan", "sweep {UNC} --controller pi --duration nan -o {O}/s", "'nan' is not a finite number",
     USAGE),
    ("sweep_workers_negative", "sweep {UNC} --controller pi --workers -2 -o {O}/s", "is not in the range 0<=x",
     USAGE),
    ("sweep_workers_and_scheduler", "sweep {UNC} --controller pi --workers 2 --scheduler tcp://127.0.0.1:8786 "
     "-o {O}/s", "give --workers (a local cluster) or --scheduler", USAGE),
    ("sweep_scheduler_not_an_address", "sweep {UNC} --controller pi --scheduler somewhere -o {O}/s",
     "'somewhere' is not a scheduler address", USAGE),
    ("sweep_scheduler_bad_port", "sweep {UNC} --controller pi --scheduler tcp://127.0.0.1:99999 -o {O}/s",
     "is not a scheduler address", USAGE),
    ("sweep_chunk_zero", "sweep {UNC} --controller pi --chunk 0 -o {O}/s", "is not in the range 1<=x", USAGE),
    ("sweep_engine", "sweep {UNC} --controller pi --engine gpu -o {O}/s", "'gpu' is not one of", USAGE),
    ("sweep_batched_lqr", "sweep {UNC} --controller lqr --engine batched -o {O}/s",
     "{UNC}: controllers[2]: the batched kernel cannot run this sweep: controller 'lqr' is lqr", FILE_ERROR),
    ("sweep_output_under_a_file", "sweep {UNC} --controller pi -o {FILE}/s", "is a file, not a folder", USAGE),
    ("sweep_missing_file", "sweep {MISSING} --controller pi -o {O}/s", "{MISSING}: no such file", FILE_ERROR),
    # -------------------------------------------------------------- margins
    ("margins_unknown_controller", "margins {D} --controller nope", "no controller 'nope'", USAGE),
    ("margins_unknown_among_known", "margins {D} --controller pi --controller nope",
     "no controller 'nope' in {D}; controllers: pi, pi-hookean, lqr, mpc", USAGE),
    ("margins_material", "margins {D} --material glass", "'glass' is not one of", USAGE),
    ("margins_format", "margins {D} --format csv", "'csv' is not one of", USAGE),
    ("margins_no_controllers", "margins {NO_CONTROLLERS}", "{NO_CONTROLLERS}: controllers: the design file has no",
     FILE_ERROR),
    ("margins_nyquist", "margins {NYQUIST}", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- bode
    ("bode_no_output", "bode {D}", "Missing option '-o' / '--output'", USAGE),
    ("bode_unknown_format", "bode {D} --controller pi -o {O}/fig.xyz", "'.xyz' is not one matplotlib writes", USAGE),
    ("bode_unknown_among_known", "bode {D} --controller pi --controller nope -o {O}/b.png", "no controller 'nope'",
     USAGE),
    ("bode_output_missing_folder", "bode {D} -o {O}/no/b.png", "does not exist", USAGE),
    ("bode_output_under_a_file", "bode {D} -o {FILE}/b.png", "is a file, not a folder", USAGE),
    ("bode_no_controllers", "bode {NO_CONTROLLERS} -o {O}/b.png", "the design file has no controllers", FILE_ERROR),
    ("bode_nyquist", "bode {NYQUIST} -o {O}/b.png", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- step
    ("step_no_output", "step {D}", "Missing option '-o' / '--output'", USAGE),
    ("step_duration_nan", "step {D} --duration nan -o {O}/s.png", "'nan' is not a finite number", USAGE),
    ("step_duration_inf", "step {D} --duration inf -o {O}/s.png", "'inf' is not a finite number", USAGE),
    ("step_duration_huge", "step {D} --duration 1e9 -o {O}/s.png", "is not in the range", USAGE),
    ("step_beyond_cap", "step {D} --controller pi --duration 1e4 -o {O}/s.png",
     "{D}: scenario 'setpoint-step' needs 1e+07 controller samples", FILE_ERROR),
    ("step_max_steps_negative", "step {D} --max-steps -1 -o {O}/s.png", "is not in the range", USAGE),
    ("step_unknown_controller", "step {D} --controller nope -o {O}/s.png", "no controller 'nope'", USAGE),
    ("step_unknown_format", "step {D} -o {O}/s.bogus", "'.bogus' is not one matplotlib writes", USAGE),
    ("step_output_under_a_file", "step {D} -o {FILE}/s.png", "is a file, not a folder", USAGE),
    ("step_nyquist", "step {NYQUIST} -o {O}/s.png", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- check
    ("check_no_paths", "check", "Missing argument 'PATHS...'", USAGE),
    ("check_format", "check {D} --format xml", "'xml' is not one of", USAGE),
    ("check_missing_gains", "check {D} --gains {MISSING}", "{MISSING}: no such file", FILE_ERROR),
    ("check_empty_folder", "check {EMPTY}", "{EMPTY}: folder holds no *.yaml design file", FILE_ERROR),
    ("check_no_controllers", "check {NO_CONTROLLERS}", "{NO_CONTROLLERS}: controllers: the design file has no",
     FILE_ERROR),
    # -------------------------------------------------------------- report
    ("report_no_output", "report {D}", "Missing option '-o' / '--output'", USAGE),
    ("report_output_is_a_file", "report {D} -o {FILE}", "is a file", USAGE),
    ("report_output_under_a_file", "report {D} -o {FILE}/report", "its parent folder '{FILE}' is a file", USAGE),
    ("report_no_controllers", "report {NO_CONTROLLERS} -o {O}/r", "the design file has no controllers", FILE_ERROR),
    ("report_sweep_not_a_sweep", "report {D} -o {O}/r --sweep {EMPTY}", "{EMPTY}/sweep.json: missing", FILE_ERROR),
    ("report_nyquist", "report {NYQUIST} -o {O}/r --quick", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- tune
    ("tune_no_controller", "tune {D}", "Missing option '--controller'", USAGE),
    ("tune_unknown_controller", "tune {D} --controller nope", "no controller 'nope'", USAGE),
    ("tune_output_under_a_file", "tune {D} --controller pi -o {FILE}/g.yaml", "is a file, not a folder", USAGE),
    ("tune_output_is_a_folder", "tune {D} --controller pi -o {O}", "is a directory", USAGE),
    ("tune_max_evaluations", "tune {D} --controller pi --max-evaluations 0", "0 is not in the range", USAGE),
    ("tune_sweep_not_a_sweep", "tune {D} --controller pi --sweep {EMPTY}",
     "{EMPTY}/sweep.json: missing: not a finished sweep's folder", FILE_ERROR),
    ("tune_sweep_is_a_file", "tune {D} --controller pi --sweep {FILE}", "is a file", USAGE),
    ("tune_worst_zero", "tune {D} --controller pi --sweep {EMPTY} --worst 0", "0 is not in the range", USAGE),
    ("tune_format", "tune {D} --controller pi --format xml", "'xml' is not one of", USAGE),
    ("tune_nyquist", "tune {NYQUIST} --controller fast", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- export
    ("export_no_output", "export {D} --controller pi --format c", "Missing option '-o' / '--output'", USAGE),
    ("export_no_format", "export {D} --controller pi -o {O}/x", "Missing option '--format'", USAGE),
    ("export_format", "export {D} --controller pi --format fmi -o {O}/x", "'fmi' is not one of 'c', 'st', 'fmu'",
     USAGE),
    ("export_no_controller", "export {D} --format c -o {O}/x", "Missing option '--controller'", USAGE),
    ("export_fmu_controller", "export {D} --controller pi --format fmu -o {O}/x",
     "applies to --format c and st only", USAGE),
    ("export_unknown_controller", "export {D} --controller nope --format c -o {O}/x", "no controller 'nope'", USAGE),
    ("export_mpc_gains", "export {D} --controller mpc --format st --gains {MISSING} -o {O}/x",
     "{MISSING}: no such file", FILE_ERROR),
    ("export_qp_iterations", "export {D} --controller pi --format c --qp-iterations 5 -o {O}/x",
     "applies to an MPC only (controller 'pi' is pi)", USAGE),
    ("export_prefix", "export {D} --controller pi --format c --prefix 9lives -o {O}/x", "must start with a letter",
     USAGE),
    ("export_real_type_for_c", "export {D} --controller pi --format c --real-type REAL -o {O}/x",
     "applies to --format st only", USAGE),
    ("export_real_type", "export {D} --controller pi --format st --real-type FLOAT -o {O}/x", "'FLOAT' is not one of",
     USAGE),
    ("export_missing_gains", "export {D} --controller pi --format c --gains {MISSING} -o {O}/x",
     "{MISSING}: no such file", FILE_ERROR),
    ("export_output_under_a_file", "export {D} --controller pi --format c -o {FILE}/x",
     "its parent folder '{FILE}' is a file", USAGE),
    ("export_nyquist", "export {NYQUIST} --controller fast --format c -o {O}/x", "{NYQUIST}: " + NYQ, FILE_ERROR),
    # -------------------------------------------------------------- bench
    ("bench_only", "bench --only everything", "'everything' is not one of", USAGE),
    ("bench_json_missing_folder", "bench --quick --json {O}/no/b.json", "does not exist", USAGE),
    ("bench_json_under_a_file", "bench --quick --json {FILE}/b.json", "is a file, not a folder", USAGE),
]
IDS = [c[0] for c in CASES]
# every command that is refused writes nothing (the report designs its controllers first)
WRITES_FIRST: set[str] = set()


def test_corpus_is_large_distinct_and_covers_every_command():
    assert len(CASES) >= 80
    assert len(set(IDS)) == len(IDS)
    assert len({c[1] for c in CASES}) == len(CASES)
    commands = {c[1].split()[0] for c in CASES}
    assert set(cli.commands) <= commands, set(cli.commands) - commands
    for name, command in cli.commands.items():  # every option of every command is misused somewhere
        for param in command.params:
            if param.param_type_name != "option" or param.name in ("help", "quick", "scaled") or param.is_flag:
                continue
            spellings = set(param.opts) | set(param.secondary_opts)
            assert any(c[1].split()[0] == name and any(f" {s} " in f" {c[1]} " for s in spellings) for c in CASES), \
                f"no case misuses {name} {'/'.join(param.opts)}"


def _run(args: list[str]):
    return cli_runner().invoke(cli, args, catch_exceptions=True)


@pytest.mark.parametrize("name, line, fragment, kind", CASES, ids=IDS)
def test_misuse_is_refused(inputs: dict[str, str], tmp_path: Path, name: str, line: str, fragment: str, kind: str):
    out = tmp_path / "out"
    out.mkdir()
    values = {**inputs, "O": str(out)}
    args = [a.format(**values) for a in line.split()]
    args = ["" if a == "''" else a for a in args]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = _run(args)
    stderr, stdout = stderr_of(result), stdout_of(result)
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, stdout, stderr, result.exception)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in stderr and "Traceback" not in stdout
    assert fragment.format(**values) in stderr, stderr
    assert stdout == "", stdout
    if kind == FILE_ERROR:
        lines = [ln for ln in stderr.splitlines() if ln and ln != "strain sweep"]
        assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    else:
        assert "Error: " in stderr and ("Usage: " in stderr or "Try " in stderr), stderr
    if name not in WRITES_FIRST:
        assert list(out.iterdir()) == [], f"wrote {list(out.iterdir())} although refused"


def test_an_unwritable_folder_is_refused_before_any_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """The permission check itself (the tests may run as root, for whom every folder is writable)."""
    import os

    import tensionctl.cli as cli_module

    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(cli_module.os, "access", lambda p, mode: False if Path(p) == locked else real(p, mode))
    for args in (["kappa", "-o", str(locked / "k.png")], ["design", str(SHIPPED), "-o", str(locked / "g.yaml")],
                 ["report", str(SHIPPED), "-o", str(locked / "report")]):
        result = _run(args)
        assert result.exit_code == EXIT_BAD_INPUT, (args, stderr_of(result))
        assert f"folder '{locked}' is not writable" in stderr_of(result), stderr_of(result)
    assert list(locked.iterdir()) == []


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc")
def test_a_write_that_fails_after_the_checks_is_one_line_and_exit_2():
    """/proc takes no new files, even from root (for whom the permission check passes)."""
    result = _run(["kappa", "-o", "/proc/kappa.png"])
    assert result.exit_code == EXIT_BAD_INPUT and isinstance(result.exception, SystemExit), repr(result.exception)
    assert "/proc/kappa.png" in stderr_of(result) and "Traceback" not in stderr_of(result)


# ------------------------------------------------------------------ no RuntimeWarning on a shipped design


@pytest.fixture(scope="module")
def small_design(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped film line with its PI and MPC only (a compiled and a python-engine run), for
    the commands that take every controller of a file."""
    base = tmp_path_factory.mktemp("warnings")

    def keep(data: dict) -> None:
        data["controllers"] = [c for c in data["controllers"] if c["name"] in ("pi", "mpc")]
        data["requirements"]["controllers"] = {}

    return _design(base, "film-pi-mpc", keep)


def test_every_command_runs_without_runtime_warnings(small_design: Path, tmp_path: Path):
    d, small = str(SHIPPED), str(small_design)
    pick = ["--controller", "pi", "--controller", "mpc"]
    commands = [
        ["params", d], ["params", d, "--format", "json", "--t-ref", "10", "--v-ref", "2"], ["validate", d, small],
        ["linearize", d, "--format", "json"], ["linearize", d, "--form", "seed", "--scaled", "--radius", "unwind=0.05"],
        ["compare", d], ["kappa", "--strain-min", "1e-8", "--strain-max", "10", "-n", "40"],
        ["kappa", "-o", str(tmp_path / "kappa.svg")],
        ["design", d, *pick, "-o", str(tmp_path / "gains.yaml")],
        ["simulate", d, "--controller", "pi", "--scenario", "noisy-step", "-o", str(tmp_path / "runs" / "pi")],
        ["plot", str(tmp_path / "runs" / "pi"), "-o", str(tmp_path / "run.png")], ["show", d, "--format", "json"],
        ["simulate", d, "--controller", "mpc", "--duration", "2", "--scenario", "large-strain"],
        ["margins", d, *pick, "--format", "json"], ["bode", d, *pick, "-o", str(tmp_path / "bode.png")],
        ["step", d, *pick, "--duration", "2", "-o", str(tmp_path / "step.pdf")],
        ["check", small], ["report", small, "-o", str(tmp_path / "report"), "--quick"],
    ]
    for args in commands:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = _run(args)
        assert result.exit_code == 0, (args, result.exception, stderr_of(result))
        assert "Warning" not in stderr_of(result), (args, stderr_of(result))


def test_validate_reads_a_design_files_uncertainty_section(tmp_path):
    """A design file with an ``uncertainty`` section (tensionctl sweep) is a design file every
    command reads; validate checks the section and names a bad field."""
    good = Path(__file__).resolve().parents[1] / "benchmarks" / "montecarlo-5span.yaml"
    ok = cli_runner().invoke(cli, ["validate", str(good)])
    assert ok.exit_code == 0, stderr_of(ok)
    bad = tmp_path / "bad.yaml"
    bad.write_text(good.read_text().replace("      relative: 0.2\n", "      relative: -5.0\n", 1))
    res = cli_runner().invoke(cli, ["validate", str(bad)])
    err = stderr_of(res)
    assert res.exit_code == 2 and "bad.yaml" in err and "uncertainty.web.youngs_modulus" in err, err
    assert "Traceback" not in err
