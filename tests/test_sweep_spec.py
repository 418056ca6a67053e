"""Sweep files: validation messages, and the pure expansion into reproducible runs."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from musv.cli import main
from musv.exceptions import ScenarioError
from musv.studies.sweep.design import (
    apply_settings,
    generator,
    grid_values,
    plan_run,
    plan_runs,
    scenario_for,
)
from musv.studies.sweep.spec import PARAMETERS, SweepSpec, load_sweep
from musv.studies.sweep.table import (
    RunsTable,
    columns,
    format_cell,
    group_by,
    judge,
    parse_cell,
    swept,
    wilson,
)

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "scenarios" / "sweeps"

#: A three-vessel mission past one obstacle: about 60 steps, so a run takes ~0.05 s.
TOY_BASE = """
[scenario]
name = "toy"

[simulation]
dt_s = 1.0
max_time_s = 400.0

[mission]
target_m = [80.0, 0.0]

[formation]
size_m = 8.0

[guidance]
method = "ansb"

[guidance.target_reaching]
regulation_radius_m = 30.0

[[vessel]]
position_m = [0.0, -5.0]

[[vessel]]
position_m = [0.0, 5.0]

[[vessel]]
position_m = [-5.0, 0.0]

[[obstacles]]
centre_m = [40.0, 3.0]
radius_m = 6.0
influence_radius_m = 2.0
"""

#: 2 x 2 grid x 2 samples = 8 runs, every kind of perturbation.
TOY_SWEEP = """
[sweep]
base = "toy.toml"
seed = 7
samples = 2

[grid]
r_c_m = [20.0, 40.0]
vessel_safe_distance_m = [3.0, 5.0]

[perturb]
start_position_sigma_m = 1.0
obstacle_shift_m = 3.0
r_f_m = { uniform = [5.0, 15.0] }
"""


def write_toy(folder: Path, sweep: str = TOY_SWEEP, name: str = "toy-sweep.toml") -> Path:
    """Write the toy base scenario and a sweep file into ``folder``; return the sweep file."""
    (folder / "toy.toml").write_text(TOY_BASE, encoding="utf-8")
    path = folder / name
    path.write_text(sweep, encoding="utf-8")
    return path


@pytest.fixture
def toy(tmp_path: Path) -> SweepSpec:
    return load_sweep(write_toy(tmp_path))


# --------------------------------------------------------------------------- validation


def _replace(old: str, new: str) -> str:
    assert old in TOY_SWEEP, old
    return TOY_SWEEP.replace(old, new)


BAD = [
    ("sweep.base", "no such scenario file", _replace('"toy.toml"', '"missing.toml"')),
    ("sweep.base", "missing", _replace('base = "toy.toml"\n', "")),
    ("sweep", "missing table", "[grid]\nr_c_m = [1.0]\n"),
    ("grid.r_cm", "unknown parameter (did you mean 'r_c_m'?)", _replace("r_c_m = [", "r_cm = [")),
    ("sweep.sampels", "unknown key (did you mean 'samples'?)", _replace("samples =", "sampels =")),
    ("perturb.start_sigma_m", "unknown perturbation (did you mean 'start_position_sigma_m'?)",
     _replace("start_position_sigma_m", "start_sigma_m")),
    ("grid.r_c_m", "expected a non-empty list of numbers > 0", _replace("[20.0, 40.0]", "40.0")),
    ("grid.r_c_m[1]", "expected a number > 0, got 'x'", _replace("[20.0, 40.0]", "[20.0, 'x']")),
    ("grid.r_c_m[0]", "expected a number > 0, got -5", _replace("[20.0, 40.0]", "[-5, 40.0]")),
    ("grid.r_c_m", "each value may appear once", _replace("[20.0, 40.0]", "[20.0, 20]")),
    ("sweep.samples", "expected an integer >= 1, got 2.0", _replace("samples = 2", "samples = 2.0")),
    ("sweep.seed", "expected an integer >= 0, got -1", _replace("seed = 7", "seed = -1")),
    ("sweep.method", "got 'ansbb' (did you mean 'ansb'?)",
     _replace("samples = 2", "samples = 2\nmethod = 'ansbb'")),
    ("grid.method[1]", "got 'nbs' (did you mean 'nsb'?)",
     _replace("[grid]", "[grid]\nmethod = ['ansb', 'nbs']")),
    ("perturb.r_f_m", "also in [grid]", _replace("[grid]", "[grid]\nr_f_m = [5.0]")),
    ("perturb.r_f_m.uniform", "low < high", _replace("[5.0, 15.0]", "[15.0, 5.0]")),
    ("perturb.r_f_m.gauss", "unknown distribution", _replace("uniform = [5.0, 15.0]", "gauss = [5.0, 1.0]")),
    ("perturb.r_f_m", "expected a table with one distribution", _replace("{ uniform = [5.0, 15.0] }", "5.0")),
    ("perturb.r_f_m.loguniform", "expected low > 0", _replace("uniform = [5.0", "loguniform = [0.0")),
    ("perturb.method", "cannot be drawn at random", _replace("[perturb]", "[perturb]\nmethod = 'nsb'")),
    ("grid.current_mps", "did you mean 'current_speed_mps'",
     _replace("[grid]", "[grid]\ncurrent_mps = [0.2]")),
    ("grid.current_speed_mps[0]", ">= 0", _replace("[grid]", "[grid]\ncurrent_speed_mps = [-0.2]")),
    ("grid.r_c_m", "the sweep runs NSB only", _replace("samples = 2", "samples = 2\nmethod = 'nsb'")),
    ("sweep.samples", "nothing is perturbed",
     "[sweep]\nbase = 'toy.toml'\nsamples = 3\n[grid]\nr_c_m = [20.0]\n"),
    ("sweep.max_time_s", "expected at least one step", _replace("seed = 7", "seed = 7\nmax_time_s = 0.5")),
    ("gird", "unknown table (did you mean 'grid'?)", TOY_SWEEP + "\n[gird]\n"),
    ("grid.safety_filter[1]", "expected one of 'off', 'musv', 'pyrvo', 'cbf-qp', got 'orca'",
     _replace("[grid]", "[grid]\nsafety_filter = ['off', 'orca']")),
    ("perturb.safety_filter", "cannot be drawn at random",
     _replace("[perturb]", "[perturb]\nsafety_filter = 'musv'")),
]


@pytest.mark.parametrize(("field", "message", "text"), BAD, ids=[f"{b[0]}:{b[1][:20]}" for b in BAD])
def test_each_mistake_names_the_file_and_field(tmp_path, field, message, text):
    path = write_toy(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    assert info.value.field == field
    assert message in info.value.detail
    assert info.value.source == str(path)


def test_base_scenario_errors_name_the_base_file(tmp_path):
    path = write_toy(tmp_path)
    (tmp_path / "toy.toml").write_text(TOY_BASE.replace('method = "ansb"', 'method = "ansbb"'))
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    assert info.value.source.endswith("toy.toml") and info.value.field == "guidance.method"


def test_cli_prints_one_line_without_traceback(tmp_path, capsys):
    path = write_toy(tmp_path, _replace("r_c_m = [", "r_cm = ["))
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"musv: error: {path}: grid.r_cm: unknown parameter (did you mean 'r_c_m'?)"]


def test_ansb_parameter_with_nsb_in_the_grid_warns(tmp_path):
    path = write_toy(tmp_path, _replace("[grid]", "[grid]\nmethod = ['ansb', 'nsb']"))
    with pytest.warns(UserWarning, match="acts under ANSB only"):
        spec = load_sweep(path)
    assert spec.grid[0] == ("method", ("ansb", "nsb")) and spec.n_runs == 16


def test_method_list_in_sweep_table_is_a_grid(tmp_path):
    path = write_toy(tmp_path, _replace("samples = 2", "samples = 2\nmethod = ['nsb', 'ansb']"))
    with pytest.warns(UserWarning):
        spec = load_sweep(path)
    assert spec.methods == ("nsb", "ansb") and spec.fixed_method is None


def test_cli_module_is_light_to_import():
    code = ("import sys, musv.cli.sweep; heavy = [m for m in ('numpy', 'dask', 'distributed', "
            "'matplotlib', 'musv.simulate') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": ""})
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("path", sorted(SWEEPS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_sweep_validates(path):
    spec = load_sweep(path)
    assert spec.n_runs >= 1
    assert plan_run(spec, spec.n_runs - 1).run_id == spec.n_runs - 1


# --------------------------------------------------------------------------- expansion


def test_grid_enumerates_the_product_last_parameter_fastest(toy):
    assert toy.n_points == 4 and toy.n_runs == 8
    assert [grid_values(toy, p) for p in range(4)] == [
        (("r_c_m", 20.0), ("vessel_safe_distance_m", 3.0)),
        (("r_c_m", 20.0), ("vessel_safe_distance_m", 5.0)),
        (("r_c_m", 40.0), ("vessel_safe_distance_m", 3.0)),
        (("r_c_m", 40.0), ("vessel_safe_distance_m", 5.0)),
    ]
    s = plan_run(toy, 5)
    assert (s.grid_point, s.sample) == (2, 1)
    assert s.value("method") == "ansb" and s.value("r_c_m") == 40.0


def test_a_run_does_not_depend_on_the_order_it_is_planned_in(toy):
    forward = plan_runs(toy)
    backward = plan_runs(toy, reversed(range(toy.n_runs)))[::-1]
    assert forward == backward
    assert plan_run(toy, 3) == forward[3]


def test_draws_come_from_spawned_seed_sequences(toy):
    # generator() is SeedSequence(seed).spawn(...)[key].spawn(...)[stream] without the siblings.
    spawned = np.random.SeedSequence(toy.seed).spawn(2)[1].spawn(12)[11]
    expected = np.random.default_rng(spawned).uniform(size=3)
    assert np.array_equal(generator(toy, 1, 11).uniform(size=3), expected)


def test_paired_draws_repeat_across_grid_points_independent_ones_do_not(tmp_path, toy):
    a, b = plan_run(toy, 0), plan_run(toy, 2)  # sample 0 at grid points 0 and 1
    assert a.start_positions == b.start_positions and a.value("r_f_m") == b.value("r_f_m")
    assert plan_run(toy, 0).start_positions != plan_run(toy, 1).start_positions
    independent = load_sweep(write_toy(tmp_path, _replace("samples = 2", "samples = 2\npaired = false"),
                                       "independent.toml"))
    assert plan_run(independent, 0).start_positions != plan_run(independent, 2).start_positions
    assert plan_run(independent, 0) == plan_run(toy, 0)  # key 0 either way


def test_adding_a_perturbation_leaves_the_other_draws_alone(tmp_path, toy):
    fewer = load_sweep(write_toy(tmp_path, _replace("r_f_m = { uniform = [5.0, 15.0] }", ""), "fewer.toml"))
    assert plan_run(fewer, 3).start_positions == plan_run(toy, 3).start_positions


def test_perturbations_have_the_stated_distributions(tmp_path):
    text = _replace("samples = 2", "samples = 2000\npaired = false")
    spec = load_sweep(write_toy(tmp_path, text.replace("[20.0, 40.0]", "[20.0]")
                                .replace("[3.0, 5.0]", "[3.0]"), "many.toml"))
    runs = plan_runs(spec)
    starts = np.array([r.start_positions for r in runs]) - spec.base.initial_positions()
    assert abs(starts.std() - 1.0) < 0.03 and abs(starts.mean()) < 0.03
    shift = np.array([r.obstacle_centres[0] for r in runs]) - spec.base.obstacles[0].centre
    radius = np.linalg.norm(shift, axis=1)
    assert radius.max() <= 3.0 and abs(np.mean(radius**2) - 3.0**2 / 2) < 0.2  # uniform in area
    r_f = np.array([r.value("r_f_m") for r in runs])
    assert r_f.min() >= 5.0 and r_f.max() <= 15.0 and abs(r_f.mean() - 10.0) < 0.2


def test_impossible_missions_are_redrawn(tmp_path):
    # An obstacle next to USV 1, a large sigma and a 3 m collision distance: many
    # raw draws put a start inside the obstacle or two vessels on top of each other.
    base = TOY_BASE.replace("centre_m = [40.0, 3.0]", "centre_m = [4.0, -5.0]").replace(
        "radius_m = 6.0", "radius_m = 3.0")
    (tmp_path / "near.toml").write_text(base)
    text = _replace('"toy.toml"', '"near.toml"').replace("samples = 2", "samples = 20\n"
                    "collision_distance_m = 3.0").replace("sigma_m = 1.0", "sigma_m = 4.0")
    spec = load_sweep(write_toy(tmp_path, text, "near-sweep.toml"))
    for r in plan_runs(spec):
        starts = np.array(r.start_positions)
        assert np.all(np.linalg.norm(starts - r.obstacle_centres[0], axis=1) > 3.0)
        gaps = [math.dist(a, b) for k, a in enumerate(starts) for b in starts[k + 1:]]
        assert min(gaps) >= 3.0


def test_settings_reach_the_scenario(toy):
    s = plan_run(toy, 7)
    scenario = scenario_for(toy, s)
    p = scenario.guidance.params
    assert p["target_reaching"].regulation_radius_m == 40.0
    assert p["collision_avoidance"].vessel_safe_distance_m == 5.0
    assert p["formation"].threshold_m == s.value("r_f_m")
    assert scenario.initial_positions().tolist() == [list(q) for q in s.start_positions]
    assert scenario.obstacles[0].centre == s.obstacle_centres[0]
    assert scenario.obstacles[0].radius == toy.base.obstacles[0].radius
    assert apply_settings(toy.base, s, max_time=50.0).simulation.max_time == 50.0
    assert set(PARAMETERS) == {"r_c_m", "r_f_m", "vessel_safe_distance_m",
                               "obstacle_influence_radius_m", "formation_size_m",
                               "current_speed_mps"}


def test_every_parameter_has_a_setter():
    from musv.studies.sweep.design import SETTERS

    assert set(SETTERS) == set(PARAMETERS)


# --------------------------------------------------------------------------- table pieces


def test_columns_and_swept(toy):
    cols = columns(toy)
    assert cols[:6] == ["run_id", "grid_point", "sample", "method", "r_c_m", "vessel_safe_distance_m"]
    assert "start_3_y_m" in cols and "obstacle_1_x_m" in cols and cols[-1] == "wall_time_s"
    assert [s.name for s in swept(toy)] == ["r_c_m", "vessel_safe_distance_m", "r_f_m",
                                           "start_shift_max_m", "obstacle_shift_max_m"]


def test_cells_round_trip():
    for column, value in (("sailing_time_s", 0.1 + 0.2), ("run_id", 12), ("success", True),
                          ("method", "nsb")):
        assert parse_cell(column, format_cell(value)) == value
    assert format_cell(float("nan")) == "" and math.isnan(parse_cell("sailing_time_s", ""))
    assert format_cell(np.float64(1.5)) == "1.5" and format_cell("a\nb") == "a b"


def test_judge():
    ok = {"completed": True, "min_obstacle_clearance_m": 0.5, "min_inter_vessel_distance_m": 2.0}
    assert judge(ok, 1.0) == (True, "")
    assert judge({**ok, "completed": False, "min_inter_vessel_distance_m": 0.5}, 1.0) == (
        False, "timeout+collision")
    assert judge({**ok, "min_obstacle_clearance_m": -0.1}, 1.0) == (False, "obstacle")
    assert judge({**ok, "min_obstacle_clearance_m": None, "min_inter_vessel_distance_m": None},
                 1.0) == (True, "")


def test_wilson_interval():
    lo, hi = wilson(10, 10)
    assert hi == 1.0 and 0.69 < lo < 0.73  # the textbook 0.722
    assert wilson(0, 7)[0] == 0.0 and wilson(7, 7)[1] == 1.0
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(1 - hi) and 0.23 < lo < 0.24


def test_group_by_bins_continuous_values():
    from musv.studies.sweep.table import Swept

    rows = [{"x": float(v)} for v in range(10)]
    groups = group_by(rows, Swept("x", continuous=True), bins=5)
    assert [len(g.rows) for g in groups] == [2, 2, 2, 2, 2]
    assert groups[-1].label.endswith("]")
    assert [g.label for g in group_by(rows[:3], Swept("x", continuous=False))] == ["0", "1", "2"]


def test_table_drops_a_cut_last_line_and_refuses_another_header(tmp_path):
    path = tmp_path / "runs.csv"
    table = RunsTable(path, ["run_id", "a"])
    with table:
        table.append({"run_id": 0, "a": 1.0})
        table.append({"run_id": 1, "a": 2.0})
    path.write_text(path.read_text() + "2,3.")  # killed while writing run 2
    assert table.finished_ids() == {0, 1}
    assert path.read_text().endswith("2.0\n")
    from musv.studies.sweep.spec import SweepError

    with pytest.raises(SweepError, match="columns are not this sweep's"):
        RunsTable(path, ["run_id", "b"]).read()


def test_current_speed_sets_a_uniform_current_across_the_course():
    from musv.scenario import load_scenario
    from musv.studies.sweep.design import SETTERS

    base = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "paper" / "condition1.toml")
    s = SETTERS["current_speed_mps"](base, 0.3)
    assert s.environment.current == (0.0, 0.3)
    s2 = SETTERS["current_speed_mps"](s, 0.1)  # keeps the direction it has
    assert s2.environment.current == pytest.approx((0.0, 0.1))


def test_the_safety_filter_is_gridded_by_name(tmp_path):
    """grid.safety_filter: each run's [guidance.safety_filter] off, or on with that method."""
    text = _replace("[grid]", "[grid]\nsafety_filter = ['off', 'musv', 'cbf-qp']")
    spec = load_sweep(write_toy(tmp_path, text))
    kinds = {}
    for settings in plan_runs(spec):
        f = scenario_for(spec, settings).guidance.safety_filter
        kinds[dict(settings.values)["safety_filter"]] = (f.enabled, f.kind)
    assert kinds == {"off": (False, "musv"), "musv": (True, "musv"), "cbf-qp": (True, "cbf-qp")}

