"""`calsim plan`: the fewest visible poses for a target accuracy (optim/planning.py, optim/studies/plan_campaign.py, cli/plan_cmd.py)."""

import json

import mujoco
import numpy as np
import pytest

import calsim.cli.data_commands  # noqa: F401  (registers export-mjcf)
import calsim.cli.plan_cmd  # noqa: F401
import calsim.cli.poses_cmd  # noqa: F401
from calsim.files.exceptions import InputError
from calsim.models.dataset import Dataset
from calsim.models.pose_files import read_poses, write_poses
from calsim.models.robot import load_robot
from calsim.optim.planning import Unreachable, plan_poses, predicted_error
from calsim.optim.pose_selection import pool_jacobian, scaled_blocks
from calsim.optim.problem import Problem
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.campaign import candidate_pool
from calsim.sim.visibility import LineOfSight, view_pool

TRACKER = "2500,0,800"
SMALL = ("--from", 1500)  # a smaller random pool than the default, for speed


@pytest.fixture(scope="module")
def arm():
    return load_robot("kr10-paper")


@pytest.fixture(scope="module")
def jacobians(arm):
    pool = candidate_pool(arm, 1500, 3)
    viewed = view_pool(arm, LineOfSight((2500.0, 0.0, 800.0)), pool)
    cand, names, mask = pool_jacobian(arm, pool[viewed.visible], (), "dh-hayati")
    work, _, _ = pool_jacobian(arm, pool[:400], (), "dh-hayati")
    return pool[viewed.visible], cand, work, names, mask


def test_the_prediction_is_the_uncertainty_of_a_least_squares_fit_on_those_poses(arm, jacobians):
    q, cand, work, names, mask = jacobians
    pick = list(range(0, 30, 2))
    _, basis_idx = scaled_blocks(cand, names, mask)
    basis = np.zeros(len(names), bool)
    basis[basis_idx] = True
    ours = predicted_error(cand[pick], work, basis, 0.01)
    # reference: the identification's own covariance (optim/uncertainty.py) on a Problem built from these poses, its own basis
    ident = Problem.from_dataset(arm, Dataset(q[pick], np.zeros((len(pick), 3))), model="dh-hayati")
    points = ident.predict(np.zeros(ident.n_params))
    problem = Problem.from_dataset(arm, Dataset(q[pick], points), model="dh-hayati")
    unc = parameter_uncertainty(problem, np.zeros(problem.n_params), sigma_mm=0.01)
    reference = unc.predict(work, noise_mm=0.0)
    # the two bases may differ (pivoted QR on different poses); the predicted position error does not, up to
    # the 400-draw Monte Carlo of the mean (1 % each); the exact RMS is checked through the same covariance below
    assert ours == pytest.approx(reference["mean_mm"], rel=0.03)
    assert tuple(unc.names) == tuple(names[b] for b in basis_idx) or unc.basis.sum() == basis.sum()


def test_the_plan_is_the_fewest_poses_that_reach_the_target(jacobians):
    _, cand, work, names, mask = jacobians
    plan = plan_poses(cand, work, names, mask, noise_mm=0.01, target_mm=0.02)
    assert plan.predicted_mm <= 0.02
    smaller = plan.n - 1
    assert smaller in plan.searched and (plan.searched[smaller] is None or plan.searched[smaller] > 0.02)
    assert len(set(plan.order)) == plan.n and plan.curve[-1] == pytest.approx(plan.searched[plan.n], rel=1e-9)  # the same set, summed in another order
    assert plan.curve[0] is None  # one pose identifies nothing
    defined = [v for v in plan.curve if v is not None]
    assert defined and all(a >= b for a, b in zip(defined, defined[1:]))  # each pose of the order helps
    assert plan.range_5_95_mm[0] <= plan.predicted_mm <= plan.range_5_95_mm[1]


def test_a_tighter_target_needs_more_poses_and_an_unreachable_one_says_the_best_figure(jacobians):
    _, cand, work, names, mask = jacobians
    loose = plan_poses(cand, work, names, mask, noise_mm=0.01, target_mm=0.03)
    tight = plan_poses(cand, work, names, mask, noise_mm=0.01, target_mm=0.012)
    assert tight.n > loose.n
    with pytest.raises(Unreachable, match=r"cannot be reached .* predicted to reach \d") as exc:
        plan_poses(cand, work, names, mask, noise_mm=0.01, target_mm=1e-5)
    everything = predicted_error(cand, work, np.isin(np.arange(len(names)), scaled_blocks(cand, names, mask)[1]), 0.01)
    assert exc.value.best_mm == pytest.approx(everything)


def test_plan_writes_the_poses_in_order_the_curve_and_a_png(cli, tmp_path):
    out = tmp_path / "plan.csv"
    res = cli("plan", "--model", "dh-hayati", "--noise-mm", 0.01, "--target-mm", 0.02, "--tracker", TRACKER, "--out", out, *SMALL, "--seed", 3)
    assert res.code == 0, res.err
    header = out.read_text().splitlines()[0]
    assert header == "q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,predicted_mm"
    report = json.loads(out.with_suffix(".json").read_text())
    poses = read_poses(out, 6)  # a plan is a pose file `calsim simulate --poses-from` reads
    assert len(poses) == report["n_poses"] == len(report["curve"])
    assert report["criterion"] == "i" and report["model"] == "dh-hayati"
    assert report["pool"]["n"] == 1500 and report["pool"]["visible"] + sum(report["pool"]["rejected"].values()) == 1500
    assert report["curve"][-1]["predicted_mm"] == report["predicted_mm"] <= 0.02
    png = out.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    again = tmp_path / "again.csv"
    assert cli("plan", "--model", "dh-hayati", "--noise-mm", 0.01, "--target-mm", 0.02, "--tracker", TRACKER, "--out", again, *SMALL, "--seed", 3).code == 0
    assert again.read_bytes() == out.read_bytes()  # same inputs and seed, same plan bit for bit


def mjcf_visible(xml, q_deg, tracker_mm, half_angle_deg=30.0):
    """(N,) bool: the reflector seen from the tracker, by MuJoCo on an exported MJCF file (not through sim/visibility.py)."""
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    site = model.site("target").id
    reflector, tracker_body = model.site_bodyid[site], model.body("tracker").id
    tracker = np.asarray(tracker_mm, float) * 1e-3
    out = []
    for row in np.atleast_2d(q_deg):
        data.qpos[:6] = np.radians(row)
        mujoco.mj_kinematics(model, data)
        target = data.site_xpos[site].copy()
        geom = np.zeros(1, np.int32)
        # from the reflector towards the tracker: the first thing hit must be the tracker's own box, or nothing
        x = mujoco.mj_ray(model, data, target, tracker - target, None, 0, reflector, geom)
        clear = not (0 <= x < 1) or model.geom_bodyid[geom[0]] == tracker_body
        axis = data.site_xmat[site].reshape(3, 3)[:, 2]
        facing = axis @ (tracker - target) / np.linalg.norm(tracker - target) >= np.cos(np.radians(half_angle_deg))
        out.append(clear and facing)
    return np.array(out)


def test_no_planned_pose_has_a_blocked_beam_or_a_reflector_facing_away_in_the_exported_mjcf(cli, arm, tmp_path):
    out, xml = tmp_path / "plan.csv", tmp_path / "arm.xml"
    assert cli("plan", "--model", "dh-hayati", "--noise-mm", 0.01, "--target-mm", 0.02, "--tracker", TRACKER, "--out", out, *SMALL).code == 0
    assert cli("export-mjcf", "--robot", "kr10-paper", "--out", xml).code == 0
    assert mjcf_visible(xml, read_poses(out, 6), (2500.0, 0.0, 800.0)).all()
    # the same check on random poses: it rejects most of them, and agrees with sim/visibility.py pose by pose
    pool = candidate_pool(arm, 300, 0)
    independent = mjcf_visible(xml, pool, (2500.0, 0.0, 800.0))
    assert 0 < independent.sum() < 0.5 * len(pool)
    assert np.array_equal(independent, view_pool(arm, LineOfSight((2500.0, 0.0, 800.0)), pool).visible)


def test_poses_chooses_for_the_named_model(cli, tmp_path):
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    base = ("poses", "--select", 12, "--from", 300, "--criterion", "d", "--seed", 2)
    assert cli(*base, "--out", a).code == 0
    assert cli(*base, "--model", "dh", "--out", b).code == 0
    assert a.read_bytes() == b.read_bytes()  # dh by name is the old default, bit for bit
    assert cli(*base, "--model", "dh-hayati", "--out", c).code == 0
    assert json.loads(c.with_suffix(".json").read_text())["selection"]["basis"][7] == "dbeta2"
    assert cli(*base, "--model", "nonsense", "--out", tmp_path / "d.csv").code == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (("--tracker", "0,0,300"), "inside the arm"),
        (("--tracker", TRACKER, "--target-mm", 1e-5), "cannot be reached"),
        (("--tracker", "1,2"), "--tracker"),
        (("--tracker", TRACKER, "--pool", "EMPTY"), "no data rows"),
        (("--tracker", TRACKER, "--pool", "SEVEN"), "joint columns"),
        (("--tracker", TRACKER, "--pool", "WIDE"), "outside the joint limits"),
        (("--tracker", TRACKER, "--smr-normal", "0,0,0"), "non-zero"),
        (("--tracker", TRACKER, "--model", "nonsense"), "unknown model"),
    ],
)
def test_bad_input_gives_one_line_exit_2_and_no_files(cli, tmp_path, args, message):
    (tmp_path / "EMPTY").write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n")
    write_poses(tmp_path / "SEVEN", np.zeros((3, 7)))
    write_poses(tmp_path / "WIDE", np.full((3, 6), 300.0))  # another robot's ranges: outside kr10-paper's
    args = tuple(str(tmp_path / a) if a in ("EMPTY", "SEVEN", "WIDE") else a for a in args)
    out = tmp_path / "plan.csv"
    options = {"--noise-mm": 0.01, "--target-mm": 0.02}
    for i in range(0, len(args), 2):
        options[args[i]] = args[i + 1]
    if "--pool" not in options:
        options["--from"] = 1500
    res = cli("plan", "--out", out, *[v for kv in options.items() for v in kv])
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1, res.err
    assert not out.exists() and not out.with_suffix(".json").exists() and not out.with_suffix(".png").exists()


def test_an_empty_candidate_set_is_an_input_error(jacobians):
    _, cand, work, names, mask = jacobians
    with pytest.raises(InputError, match="no candidate"):
        plan_poses(cand[:0], work, names, mask, noise_mm=0.01, target_mm=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_planned_poses_reach_the_target_in_a_world_and_beat_random_sets(cli, tmp_path, seed):
    """The issue's acceptance case: KR10, dh-hayati, sigma 0.01 mm, target 0.02 mm, tracker (2500, 0, 800) mm.

    With the default --assurance p95 (given here explicitly): the expected-mean plan (--assurance mean) lands
    within 1.2x in 7 of 10 measured campaigns only (docs/workflow.md), one campaign's noise moving it about the mean.
    """
    out = tmp_path / "plan.csv"
    res = cli("plan", "--model", "dh-hayati", "--noise-mm", 0.01, "--target-mm", 0.02, "--tracker", TRACKER, "--out", out,
              "--assurance", "p95", "--verify", "--errors", "random", "--seed", seed)
    assert res.code == 0, res.err
    check = json.loads(out.with_suffix(".json").read_text())["verification"]
    assert check["planned_mm"] <= 1.2 * 0.02
    assert check["planned_mm"] <= 0.8 * check["random_median_mm"] and len(check["random_mm"]) >= 5


@pytest.mark.parametrize("command", ["plan", "poses"])
def test_a_pool_file_keeps_the_selected_rows_with_all_their_columns(cli, tmp_path, command):
    from calsim.models.dataset import read_dataset

    measured = tmp_path / "m.csv"
    assert cli("simulate", "--out", measured, "--poses", 1500, "--noise-mm", 0.01, "--seed", 5).code == 0
    out = tmp_path / "sel.csv"
    args = (("plan", "--noise-mm", 0.01, "--target-mm", 0.03, "--tracker", TRACKER) if command == "plan" else ("poses", "--select", 15))
    res = cli(*args, "--pool", measured, "--out", out)
    assert res.code == 0, res.err
    rows = tmp_path / "sel_rows.csv"
    lines, kept = measured.read_text().splitlines(), rows.read_text().splitlines()
    assert kept[0] == lines[0] and all(line in lines[1:] for line in kept[1:])  # verbatim: every column, every digit
    subset = read_dataset(rows)
    assert np.array_equal(subset.q_deg, read_poses(out, 6))  # the same poses, in the same (measuring) order
    assert rows.with_suffix(".json").read_bytes() == measured.with_suffix(".json").read_bytes()


def test_tracker_auto_keeps_the_placement_needing_the_fewest_poses(arm):
    from calsim.optim.studies.plan_campaign import auto_placements, plan_best_placement

    around = auto_placements()
    assert len(around) == 8 and all(np.hypot(x, y) == pytest.approx(2500.0) and z == 800.0 for x, y, z in around)
    tried = [(2500.0, 0.0, 800.0), (0.0, 0.0, 2600.0), (-1800.0, 900.0, 400.0)]
    best, rows = plan_best_placement(arm, "dh-hayati", LineOfSight(tried[0]), tried, noise_mm=0.01, target_mm=0.02, pool_n=1500, seed=3)
    reached = [r for r in rows if r["n_poses"]]
    assert [r["tracker_mm"] for r in rows] == [list(t) for t in tried]
    fewest = min((r["n_poses"], r["predicted_mm"]) for r in reached)
    assert (best.plan.n, best.plan.predicted_mm) == fewest
    assert list(best.sight.tracker_mm) == next(r["tracker_mm"] for r in reached if (r["n_poses"], r["predicted_mm"]) == fewest)


def test_the_recording_holds_the_curve_of_plan_json_and_the_arm_at_each_pose(cli, tmp_path):
    from test_recording import read_back, scalars, verify

    out, rrd = tmp_path / "plan.csv", tmp_path / "plan.rrd"
    res = cli("plan", "--model", "dh-hayati", "--noise-mm", 0.01, "--target-mm", 0.02, "--tracker", TRACKER, "--out", out, *SMALL, "--rrd", rrd)
    assert res.code == 0, res.err
    entities = read_back(rrd)
    assert {"plan/curve/predicted", "plan/curve/target", "world/robot/plan/links", "plan/tracker", "plan/beam"} <= set(entities)
    curve = [c["predicted_mm"] for c in json.loads(out.with_suffix(".json").read_text())["curve"] if c["predicted_mm"] is not None]
    assert np.array_equal(scalars(entities["plan/curve/predicted"]), curve)
    verify(rrd, tmp_path)
