"""validation.truth of a simulated run is the arm's real error: the world's joint effects included."""

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models import load_robot, make_world
from calsim.models.dataset import Dataset
from calsim.optim.metrics import true_positions
from calsim.optim.studies.run import RunSpec, run
from calsim.sim.campaign import simulate
from calsim.sim.compliance import KR10
from calsim.sim.joint_effects import GearError, JointEffects
from calsim.sim.noise import IsotropicNoise

EFFECTS = JointEffects(compliance=KR10, backlash_deg=0.01, encoder_step_deg=0.001, gear_error=GearError.parse("2:0.05,3:0.05", 6))


@pytest.mark.parametrize("model", ["dh", "dh+compliance"])
def test_truth_is_the_noise_free_held_out_error_of_an_arm_with_effects(model):
    world = make_world("table2", load_robot("kr10-paper"), seed=0)
    outcome = run(RunSpec(world, IsotropicNoise(0.01), poses=40, validation_poses=40, method="lm", effects=EFFECTS, model=model))
    # independent reference: the same held-out poses measured by MuJoCo's tracker without noise
    clean = simulate(world, None, 40, noise=IsotropicNoise(0.0), seed=1, effects=EFFECTS)
    np.testing.assert_array_equal(clean.q_deg, outcome.case.validation.q_deg)
    errors = np.linalg.norm(outcome.calibration.predict(clean.q_deg) - clean.points_mm, axis=1)
    truth = outcome.record.validation.truth
    assert truth.mean_mm == pytest.approx(errors.mean(), rel=1e-9)
    assert truth.rms_mm == pytest.approx(np.sqrt(np.mean(errors**2)), rel=1e-9)
    assert truth.max_mm == pytest.approx(errors.max(), rel=1e-9)
    # the rigid true world at the recorded angles is a different figure: the effects matter here
    rigid = np.linalg.norm(outcome.calibration.predict(clean.q_deg) - world.target_positions(np.radians(clean.q_deg)), axis=1)
    assert abs(rigid.mean() - truth.mean_mm) > 0.05


def test_effects_record_the_noise_free_positions_and_rigid_worlds_do_not():
    world = make_world("table2", load_robot("kr10-paper"), seed=0)
    noisy = simulate(world, None, 6, noise=IsotropicNoise(0.05), seed=2, effects=EFFECTS)
    clean = simulate(world, None, 6, noise=IsotropicNoise(0.0), seed=2, effects=EFFECTS)
    np.testing.assert_allclose(true_positions(world.robot, noisy), clean.points_mm, atol=1e-9)  # MuJoCo's measurement, mm
    rigid = simulate(world, None, 6, noise=IsotropicNoise(0.0), seed=2)
    assert "true_points_mm" not in rigid.meta and "true_points_mm" not in simulate(world, None, 6, noise=IsotropicNoise(0.0), seed=2, effects=JointEffects()).meta


def test_several_targets_get_each_row_its_true_point():
    world = make_world("table2", load_robot("kr10-paper"), seed=0)
    targets = np.array([[0.0, 0.0, 100.0], [50.0, 0.0, 80.0], [0.0, 40.0, 90.0]])
    clean = simulate(world, None, 5, noise=IsotropicNoise(0.0), seed=3, effects=EFFECTS, targets_mm=targets)
    np.testing.assert_allclose(true_positions(world.robot, clean), clean.points_mm, atol=1e-9)


def test_a_malformed_recorded_truth_is_refused_in_one_line():
    bad = Dataset(np.zeros((2, 6)), np.zeros((2, 3)), {"true_points_mm": [[0.0, 0.0, 0.0]]})
    with pytest.raises(InputError, match="true_points_mm must be 2 rows"):
        true_positions(load_robot("kr10-paper"), bad)
