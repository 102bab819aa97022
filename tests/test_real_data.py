"""The TIAGo motion-capture campaign (docs/real-data.md): the import against FIGAROH's published
figures and an independent fit, and calsim's own models against FIGAROH's best.

The data are real measurements (data/real/tiago-mocap, Apache 2.0); the published figures were
made with another tool (FIGAROH 1.0.2, Pinocchio), so the comparisons state tolerances.
"""

from pathlib import Path

import numpy as np
import pytest

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim import calibrate

DATA = Path(__file__).resolve().parent.parent / "data" / "real" / "tiago-mocap"
FIGAROH_RMS_MM = {"registration": 4.87, "offsets": 4.23, "full_params": 3.22}  # validation session, point 1


@pytest.fixture(scope="module")
def campaign():
    robot = load_robot(DATA / "tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link")
    columns = Columns.parse(None, "x1,y1,z1", "m", "rad", None)
    train = read_dataset(DATA / "qualisys_2021-11-30_static_postures.csv", robot=robot, columns=columns)
    valid = read_dataset(DATA / "qualisys_2021-11-26_static_postures.csv", robot=robot, columns=columns)
    return robot, train, valid


def _fit(campaign, **options):
    robot, train, valid = campaign
    return calibrate(robot, train, method="lm", estimate=("base", "tool"), validation=valid, **options)


def test_the_files_are_read_by_their_own_column_names(campaign):
    robot, train, valid = campaign
    assert robot.n_joints == 8 and robot.prismatic[0] and not robot.prismatic[1:].any()
    assert (train.n, valid.n) == (37, 62)
    raw = np.genfromtxt(DATA / "qualisys_2021-11-30_static_postures.csv", delimiter=",", names=True)
    assert np.allclose(train.points_mm[:, 0], raw["x1"] * 1000.0, rtol=0, atol=1e-9)
    assert np.allclose(train.q[:, 0], raw["torso_lift_joint"] * 1000.0, rtol=0, atol=1e-9)  # mm
    assert np.allclose(train.q[:, 3], raw["arm_3_joint"], rtol=0, atol=1e-12)  # rad


def test_registration_only_reproduces_figaroh_and_an_independent_fit(campaign):
    """The same model in both tools: within 2 % of FIGAROH's 4.87 mm, and equal to a fit written here."""
    yourdfpy = pytest.importorskip("yourdfpy")
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    cal = _fit(campaign, model="offsets", fix="*")
    rms = cal.validation.rms_mm
    assert rms == pytest.approx(FIGAROH_RMS_MM["registration"], rel=0.02)

    robot, train, valid = campaign
    urdf = yourdfpy.URDF.load(str(DATA / "tiago_48_schunk.urdf"), load_meshes=False, load_collision_meshes=False)
    names = list(robot.joint_names)

    def flange(q):  # (N, 4, 4), mm, from yourdfpy with the joints in metres / rad
        out = []
        for row in q:
            urdf.update_cfg(dict(zip(names, np.where(robot.prismatic, row / 1000.0, row))))
            out.append(urdf.get_transform("wrist_ft_tool_link", urdf.base_link))
        out = np.array(out)
        out[:, :3, 3] *= 1000.0
        return out

    frames_t, frames_v = flange(train.q), flange(valid.q)

    def predict(x, frames):
        points = frames[:, :3, :3] @ x[6:] + frames[:, :3, 3]
        return points @ Rotation.from_rotvec(x[3:6]).as_matrix().T + x[:3]

    best = min(
        (least_squares(lambda x: (predict(x, frames_t) - train.points_mm).ravel(), x0, method="lm")
         for x0 in (np.zeros(9), np.r_[0, 200, -300, 0, 0, 0, 60, 0, 60])),
        key=lambda s: s.cost,
    )
    independent = float(np.sqrt(np.mean(np.sum((predict(best.x, frames_v) - valid.points_mm) ** 2, axis=1))))
    assert rms == pytest.approx(independent, abs=1e-6)


def test_joint_offsets_meet_figaroh(campaign):
    assert _fit(campaign, model="offsets").validation.rms_mm <= FIGAROH_RMS_MM["offsets"] + 0.005  # its figure is rounded


@pytest.mark.slow  # twelve models cross-validated: about 10 s
def test_the_cross_validated_choice_beats_figaroh_best(campaign):
    """--model auto: chosen on the training session alone, held out below FIGAROH's full_params."""
    from calsim.optim.model_selection import select

    robot, train, _ = campaign
    chosen = select(robot, train, folds=5, ridge="auto", estimate=("base", "tool"))
    cal = _fit(campaign, model=chosen.winner, ridge=chosen.ridge)
    assert cal.validation.rms_mm < FIGAROH_RMS_MM["full_params"]
