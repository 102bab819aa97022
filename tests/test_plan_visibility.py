"""The tracker's view (sim/visibility.py) against cases built by hand from calsim's DH kinematics."""

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim.idmodels import DHModel
from calsim.sim.visibility import CAUSES, LineOfSight, TrackerView, view_pool

POSE = np.radians([0.0, -45.0, 0.0, 0.0, -45.0, 0.0])  # kr10-paper: the flange at (1222, 0, 429) mm, its z axis along +x


def dh_frames(arm, q):
    """(J+1, 4, 4) frames 0..J by calsim's DH kinematics (not MuJoCo), mm."""
    return DHModel(arm).frames(np.zeros(4 * arm.n_joints), q[None])[0]


@pytest.fixture(scope="module")
def arm():
    return load_robot("kr10-paper")


def test_a_reflector_facing_the_tracker_is_seen_and_one_facing_away_is_not(arm):
    frames = dh_frames(arm, POSE)
    target, axis = frames[-1][:3, 3], frames[-1][:3, 2]  # flange z axis, kr10-paper's flange is DH frame 6
    ahead = target + 2000.0 * axis  # straight out along the reflector's axis: nothing of the arm in between
    behind = target - 2000.0 * axis
    seen = view_pool(arm, LineOfSight(tuple(ahead)), np.degrees(POSE)[None])
    assert seen.cause.tolist() == [-1]
    away = view_pool(arm, LineOfSight(tuple(behind), half_angle_deg=30.0), np.degrees(POSE)[None])
    assert CAUSES[away.cause[0]] in ("facing", "beam")
    view = TrackerView(arm, LineOfSight(tuple(behind)))
    view.set_pose(POSE)
    assert view.facing_cosine() == pytest.approx(-1.0, abs=1e-9)  # exactly opposite the axis


def test_the_acceptance_angle_is_about_the_stated_axis(arm):
    frames = dh_frames(arm, POSE)
    target, rot = frames[-1][:3, 3], frames[-1][:3, :3]
    side = 1.0 if (rot @ np.array([1.0, 0.0, 0.0]))[2] >= 0 else -1.0  # tilt upwards, so the tracker stays above the floor
    local = np.array([side * np.sin(np.radians(40.0)), 0.0, np.cos(np.radians(40.0))])  # 40 deg off the flange z axis
    sight = tuple(target + 2000.0 * (rot @ local))
    assert CAUSES[view_pool(arm, LineOfSight(sight, half_angle_deg=30.0), np.degrees(POSE)[None]).cause[0]] == "facing"
    assert view_pool(arm, LineOfSight(sight, half_angle_deg=45.0), np.degrees(POSE)[None]).cause[0] == -1
    normal = tuple(local)  # the same direction stated as the reflector's normal
    assert view_pool(arm, LineOfSight(sight, normal, 5.0), np.degrees(POSE)[None]).cause[0] == -1


def test_a_reflector_hidden_behind_the_upper_arm_has_its_beam_blocked(arm):
    frames = dh_frames(arm, POSE)
    target = frames[-1][:3, 3]
    upper_arm_middle = 0.5 * (frames[1][:3, 3] + frames[2][:3, 3])  # on the axis of link 2's capsule (o1 -> o2)
    tracker = target + 3.0 * (upper_arm_middle - target)  # the beam runs through the middle of the upper arm
    view = TrackerView(arm, LineOfSight(tuple(tracker)))
    view.set_pose(POSE)
    assert view.beam_blocked()
    assert CAUSES[view_pool(arm, LineOfSight(tuple(tracker)), np.degrees(POSE)[None]).cause[0]] == "beam"
    # the same reflector seen from straight along its axis is not blocked: the ray test is not "always hit"
    clear = TrackerView(arm, LineOfSight(tuple(target + 2000.0 * frames[-1][:3, 2])))
    clear.set_pose(POSE)
    assert not clear.beam_blocked()


def test_an_arm_reaching_into_the_tracker_is_rejected(arm):
    frames = dh_frames(arm, POSE)
    elbow = frames[2][:3, 3]
    sight = LineOfSight(tuple(elbow + np.array([0.0, 0.0, 100.0])))  # 100 mm above the elbow: inside the clearance
    view = TrackerView(arm, sight)
    view.set_pose(POSE)
    assert view.tracker_gap_mm() < sight.clearance_mm
    assert CAUSES[view.causes(POSE[None])[0]] == "tracker"


@pytest.mark.parametrize("tracker, message", [((0.0, 0.0, 300.0), "inside the arm"), ((2500.0, 0.0, -10.0), "below the floor")])
def test_a_tracker_inside_the_arm_or_under_the_floor_is_bad_input(arm, tracker, message):
    with pytest.raises(InputError, match=message):
        view_pool(arm, LineOfSight(tracker), np.degrees(POSE)[None])


@pytest.mark.parametrize("kwargs, message", [({"normal_flange": (0.0, 0.0, 0.0)}, "non-zero"), ({"half_angle_deg": 0.0}, "half-angle")])
def test_bad_lines_of_sight_are_input_errors(kwargs, message):
    with pytest.raises(InputError, match=message):
        LineOfSight((2500.0, 0.0, 800.0), **kwargs)
