"""The parallel kernels (numba prange over parameter vectors) give the serial kernels' numbers bit for bit,
and the thread setting decides which runs."""

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models import threads
from calsim.models.robot import load_robot


@pytest.fixture(scope="module")
def batch():
    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(3)
    errors = rng.uniform(-0.05, 0.05, (257, robot.n_params))  # odd size: uneven thread chunks
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (23, robot.n_joints))
    targets = rng.uniform(-50, 50, (23, 3))
    poses = K.prepare_poses(robot, q, targets)
    measured = K.positions(robot, np.zeros(robot.n_params), poses) + rng.normal(0, 0.1, (23, 3))
    return robot, errors, poses, measured


def _all(robot, errors, poses, measured):
    return K.positions(robot, errors, poses), K.distance_sum(robot, errors, poses, measured), K.squared_sum(robot, errors, poses, measured)


def test_parallel_kernels_are_the_serial_kernels_bit_for_bit(batch):
    robot, errors, poses, measured = batch
    with threads.limited_kernel_threads(1):
        assert not K._parallel(len(errors), poses.n)
        serial = _all(robot, errors, poses, measured)
    with threads.forced_parallel():
        if not K._parallel(len(errors), poses.n):
            pytest.skip("one thread only on this machine")
        parallel = _all(robot, errors, poses, measured)
    for a, b in zip(serial, parallel):
        assert np.array_equal(a, b)
    # and against the kernels called directly
    out = np.empty(len(errors))
    K._distance_kernel_parallel(*K._link_terms(robot, errors), poses.cos, poses.sin, K._tool_batch(None, robot, len(errors)), poses.shift, measured, False, out)
    assert np.array_equal(out, serial[1])


def test_small_batches_and_single_vectors_stay_serial(batch):
    robot, errors, poses, _ = batch
    with threads.forced_parallel():
        assert not K._parallel(1, 10_000)
        assert not K._parallel(10, 20)


def test_thread_setting_is_validated_and_restored():
    before = threads.kernel_threads()
    with threads.limited_kernel_threads(1):
        assert threads.kernel_threads() == 1
        assert not threads.use_parallel()
    assert threads.kernel_threads() == before
    with pytest.raises(ValueError):
        threads.set_kernel_threads(0)


def test_study_runs_use_one_kernel_thread(monkeypatch):
    from calsim.optim.studies import runner

    seen = []
    monkeypatch.setattr(runner, "_measure_and_identify", lambda run: seen.append(threads.kernel_threads()) or {})

    class FakeRun:
        run_id, params, repeat, data_seed, method_seed = "r", {}, 0, 0, 0

    try:
        runner.run_one(FakeRun())
    except TypeError:
        pass  # the row needs a real run's fields; the thread count was taken before
    assert seen == [1]
