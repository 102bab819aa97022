"""Registration apart from the arm: where the tracker stood changes the frames, never the arm.

The same simulated campaign is expressed in two tracker frames: one at the robot base, one 1.5 m
away and turned 40 deg about z and 10 deg about x. Calibrated with base and tool estimated, both
must give the same arm parameters, the same exported arm (up to the registration, which must
differ by exactly that rigid motion) and the same compensated commands, for every registered
model (and its +compliance / +gravity forms), with and without noise.
"""

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from calsim.models.calibrated import arm_of_robot, arm_toml
from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot, parse_robot
from calsim.models.transforms import placement, rotation
from calsim.optim.calibration import calibrate
from calsim.optim.compensation import compensate_program
from calsim.optim.exported import exported_arm
from calsim.optim.identifiability import _column_scales
from calsim.optim.idmodels import MODELS, MODIFIERS
from calsim.sim.thermal import ThermalDrift
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

EVERY_MODEL = [m + mod for m in MODELS for mod in ["", *(f"+{k}" for k in MODIFIERS)]]
# +gravity fits (~100 lumped terms) take 9-25 s a pair here: marked slow, the others run by default
# +thermal on a model with a base length (dd1, joint-frames' f0): the arm's own base height expands with the room, the
# tracker's registration does not, so the pair is separable only by 1e-6 alpha dT dd1 -- above the rank tolerance, far
# below the solver's precision: the two placements' fits then differ there (0.07 mm in dd1). A known defect, kept visible:
THERMAL_NEAR_BASE = pytest.mark.xfail(strict=True, reason="+thermal: dd1 / base z nearly degenerate (1e-6 alpha dT apart); the split follows the solver")
MODEL_PARAMS = [pytest.param(m, marks=pytest.mark.slow) if m.endswith("+gravity")
                else pytest.param(m, marks=THERMAL_NEAR_BASE) if m.endswith("+thermal") and not m.startswith("offsets")
                else m for m in EVERY_MODEL]
FAR_ROTATION = rotation(np.radians([10.0, 0.0, 40.0]))  # Rz(40 deg) Rx(10 deg)
FAR_SHIFT_MM = np.array([1500.0, 0.0, 0.0])
COMMAND_TOL_DEG = 1e-6  # solver precision of the two LM fits and the compensation solve
ARM_TOL_MM = 1e-6  # arm parameters' difference times their column scale (mm RMS per unit)


def _arm():
    return load_robot("kr10-paper").with_tool((30.0, 20.0, 100.0))


def _campaign(noise_mm: float, thermal: bool = False):
    """The campaign; a +thermal model's with the room temperature of each row (a 4 K ramp, 12 ppm/K)."""
    arm = _arm()
    drift = ThermalDrift(12.0, 20.0, 24.0) if thermal else None
    return arm, simulate(make_world("realistic", arm, seed=0), n_poses=60, noise=IsotropicNoise(noise_mm), seed=1, thermal=drift)


def _moved(data):
    """The same measurements in a tracker frame FAR_SHIFT_MM away and turned by FAR_ROTATION."""
    return replace(data, points_mm=data.points_mm @ FAR_ROTATION.T + FAR_SHIFT_MM)


def _program(arm, n=20):
    lower, upper = arm.limits.T
    span = upper - lower
    return np.random.default_rng(5).uniform(lower + 0.1 * span, upper - 0.1 * span, (n, arm.n_joints))


_CACHE: dict = {}


def _both(model: str, noise_mm: float):
    """(arm, calibration, exported arm, minimum-norm answer) for the base placement and the far one."""
    key = (model, noise_mm)
    if key not in _CACHE:
        arm, data = _campaign(noise_mm, thermal="+thermal" in model)
        out = []
        for d in (data, _moved(data)):
            cal = calibrate(arm, d, method="lm", model=model, estimate=("base", "tool"))
            exported, best = exported_arm(cal)
            out.append((cal, exported, best))
        _CACHE.clear()  # one model at a time in memory
        _CACHE[key] = (arm, out)
    return _CACHE[key]


@pytest.mark.parametrize("noise_mm", [0.0, 0.01], ids=["noise-free", "noisy"])
@pytest.mark.parametrize("model", MODEL_PARAMS)
def test_two_tracker_placements_give_the_same_arm_and_the_same_commands(model, noise_mm):
    arm, ((cal_a, arm_a, best_a), (cal_b, arm_b, best_b)) = _both(model, noise_mm)
    assert best_a.kept_mm < 1e-9 and best_b.kept_mm < 1e-9  # the exports still predict the identified points
    n = cal_a.problem.model.n_params
    scale, _ = _column_scales(cal_a.problem.jacobian(best_a.x), cal_a.problem.length_mask)
    assert np.max(np.abs(best_a.x[:n] - best_b.x[:n]) * scale[:n]) < ARM_TOL_MM
    program = _program(arm)
    cmd_a, cmd_b = compensate_program(arm_a, program), compensate_program(arm_b, program)
    assert set(cmd_a.status) == {"ok"} and set(cmd_b.status) == {"ok"}
    assert np.degrees(np.max(np.abs(cmd_a.q_rad - cmd_b.q_rad))) < COMMAND_TOL_DEG
    # the frames took the whole placement: registration b = G registration a
    moved = np.eye(4)
    moved[:3, :3], moved[:3, 3] = FAR_ROTATION, FAR_SHIFT_MM
    reg_a, reg_b = placement(arm_a.registration), placement(arm_b.registration)
    np.testing.assert_allclose(reg_b, moved @ reg_a, rtol=0, atol=1e-6)


@pytest.mark.parametrize("model", ["dh", "joint-frames"])
def test_the_arm_carries_nothing_a_frame_correction_could_make(model):
    """At the export, the arm's scaled vector is orthogonal to every arm direction that some frame
    correction cancels on the identification poses (null space from scipy, not the export's SVD)."""
    _, ((cal, _, best), _) = _both(model, 0.0)
    problem = cal.problem
    n = problem.model.n_params
    jac = problem.jacobian(best.x)
    scale, observed = _column_scales(jac, problem.length_mask)
    cols = np.flatnonzero(observed)
    null = scipy.linalg.null_space(jac[:, cols] / scale[cols], rcond=1e-9)  # (len(cols), k)
    arm_rows = cols < n
    shared = null[arm_rows]  # arm part of every direction the data cannot see
    shared = shared[:, np.linalg.norm(shared, axis=0) > 1e-6]
    assert shared.shape[1] > 0  # base yaw / dtheta1 and base z / dd1 at least
    z = best.x[cols[arm_rows]] * scale[cols[arm_rows]]
    assert np.max(np.abs(z @ shared)) < 1e-8 * max(1.0, np.linalg.norm(z))


def test_joint_frames_base_error_goes_to_the_base_block():
    """joint-frames' frame-0 error is the estimated base again: exported at zero, the registration holds it."""
    _, ((cal, exported, best), _) = _both("joint-frames", 0.0)
    names = cal.problem.names
    f0 = [k for k, name in enumerate(names) if name.startswith("f0_")]
    assert len(f0) == 6 and np.max(np.abs(best.x[f0])) < 1e-9
    np.testing.assert_allclose(placement(exported.base), placement(exported.registration), rtol=0, atol=1e-9)


def test_calibrated_toml_compensates_the_same_for_both_placements():
    """Through the file a user takes away: calibrated.toml read back, then the program compensated."""
    arm, ((_, arm_a, _), (_, arm_b, _)) = _both("joint-frames", 0.0)
    read = [arm_of_robot(parse_robot(arm_toml(a))) for a in (arm_a, arm_b)]
    program = _program(arm)
    cmd_a, cmd_b = (compensate_program(a, program) for a in read)
    assert set(cmd_a.status) == set(cmd_b.status) == {"ok"}
    assert np.degrees(np.max(np.abs(cmd_a.q_rad - cmd_b.q_rad))) < COMMAND_TOL_DEG


@pytest.mark.parametrize("model", ["offsets", "joint-frames"])
def test_a_robot_with_a_nominal_base_and_a_slide_keeps_its_arm_under_both_placements(model):
    """The TIAGo chain (URDF base B, torso slide, 8 joints): same arm parameters, registration b = G a,
    and the same arm in its own base frame. Its commands are not compared: with 8 joints for a 6-D
    pose the compensation's solution is not unique (the solve ends near its seed, not at one answer)."""
    arm = load_robot("data/real/tiago-mocap/tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0))
    data = simulate(make_world("realistic", arm, seed=0), n_poses=60, noise=IsotropicNoise(0.01), seed=1)
    fits = [calibrate(arm, d, method="lm", model=model, estimate=("base", "tool")) for d in (data, _moved(data))]
    (arm_a, best_a), (arm_b, best_b) = (exported_arm(cal) for cal in fits)
    n = fits[0].problem.model.n_params
    scale, _ = _column_scales(fits[0].problem.jacobian(best_a.x), fits[0].problem.length_mask)
    assert np.max(np.abs(best_a.x[:n] - best_b.x[:n]) * scale[:n]) < ARM_TOL_MM
    moved = np.eye(4)
    moved[:3, :3], moved[:3, 3] = FAR_ROTATION, FAR_SHIFT_MM
    reg_a, reg_b = placement(arm_a.registration), placement(arm_b.registration)
    np.testing.assert_allclose(reg_b, moved @ reg_a, rtol=0, atol=1e-6)
    q = _program(arm, 10)
    own_a = (arm_a.positions(q) - reg_a[:3, 3]) @ reg_a[:3, :3]  # the robot base frame: registration removed
    own_b = (arm_b.positions(q) - reg_b[:3, 3]) @ reg_b[:3, :3]
    np.testing.assert_allclose(own_a, own_b, rtol=0, atol=ARM_TOL_MM)


PLACEMENTS = {  # (rx, ry, rz) deg, shift mm, whether frame_model takes a data-derived prior for it
    "under-the-prior-threshold": ((0.0, 0.0, 2.5), (60.0, -40.0, 30.0), False),  # the base correction carries it all
    "turned-over-4-m-away": ((120.0, -60.0, 170.0), (-2500.0, 3000.0, 800.0), True),
}


@pytest.mark.parametrize("where", list(PLACEMENTS))
@pytest.mark.parametrize("model", ["dh", "joint-frames"])
def test_commands_do_not_depend_on_the_placement_near_or_far(model, where):
    """A placement small enough to need no prior (the nonlinear base block takes 2.5 deg and 78 mm)
    and one turned over far away give the base placement's commands."""
    rpy, shift, prior = PLACEMENTS[where]
    arm, data = _campaign(0.01)
    turn = rotation(np.radians(rpy))
    moved = replace(data, points_mm=data.points_mm @ turn.T + np.asarray(shift))
    program = _program(arm)
    commands = []
    for d in (data, moved):
        cal = calibrate(arm, d, method="lm", model=model, estimate=("base", "tool"))
        commands.append(compensate_program(exported_arm(cal)[0], program))
    assert (not np.allclose(cal.problem.frames.prior_rotation, np.eye(3))) == prior
    assert set(commands[0].status) == set(commands[1].status) == {"ok"}
    assert np.degrees(np.max(np.abs(commands[0].q_rad - commands[1].q_rad))) < COMMAND_TOL_DEG
