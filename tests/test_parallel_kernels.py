"""The compiled kernels: pose-vectorised (models/dh_kernels.py) and parallel, they give the pair-at-a-time
kernels' numbers (models/kinematics_pairs.py, the code before issue 22) bit for bit; the thread
setting decides which runs."""

import numpy as np
import pytest

from calsim.models import dh_kernels
from calsim.models import kinematics as K
from calsim.models import kinematics_pairs as pairs
from calsim.models import threads
from calsim.models.robot import load_robot


def _case(p, n, seed, per_vector_tool=False):
    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(seed)
    errors = rng.uniform(-0.05, 0.05, (p, robot.n_params))
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (n, robot.n_joints))
    targets = rng.uniform(-50, 50, (n, 3))
    poses = K.prepare_poses(robot, q, targets)
    measured = K.positions(robot, np.zeros(robot.n_params), poses) + rng.normal(0, 0.1, (n, 3))
    tool = rng.uniform(-100, 100, (p, 3)) if per_vector_tool else None
    return robot, errors, poses, measured, tool


@pytest.fixture(scope="module")
def batch():
    robot, errors, poses, measured, _ = _case(257, 23, 3)  # odd size: uneven thread chunks
    return robot, errors, poses, measured


def _all(robot, errors, poses, measured, tool=None):
    return (K.positions(robot, errors, poses, tool), K.distance_sum(robot, errors, poses, measured, tool),
            K.squared_sum(robot, errors, poses, measured, tool))


def _pairs(robot, errors, poses, measured, tool=None):
    """The same three through the kernels before issue 22."""
    terms = pairs.link_terms(robot.dh, errors)
    tools = K._tool_batch(tool, robot, len(errors))
    pos, dist, sq = np.empty((len(errors), poses.n, 3)), np.empty(len(errors)), np.empty(len(errors))
    pairs.positions_kernel(*terms, poses.cos, poses.sin, tools, poses.shift, pos)
    pairs.distance_kernel(*terms, poses.cos, poses.sin, tools, poses.shift, measured, False, dist)
    pairs.distance_kernel(*terms, poses.cos, poses.sin, tools, poses.shift, measured, True, sq)
    return pos, dist, sq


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


# poses across and inside a POSE_BLOCK, one vector, per-vector tools
SHAPES = [(1, 1, False), (1, 20, False), (3, 63, True), (200, 20, False), (7, 2 * dh_kernels.POSE_BLOCK + 5, True), (2, 3000, False)]


@pytest.mark.parametrize("p, n, per_vector_tool", SHAPES)
@pytest.mark.parametrize("trig", ["in kernel", "numpy"])
def test_vectorised_kernels_are_the_pair_kernels_bit_for_bit(p, n, per_vector_tool, trig, monkeypatch):
    robot, errors, poses, measured, tool = _case(p, n, 11 + p + n, per_vector_tool)
    want = _pairs(robot, errors, poses, measured, tool)
    if trig == "numpy":  # the path of a CPU whose numpy trig is not the kernels' (dh_kernels.trig_in_kernel)
        monkeypatch.setattr(dh_kernels, "_trig_ok", {False: False, True: False})
    elif not (dh_kernels.trig_in_kernel(False) and dh_kernels.trig_in_kernel(True)):
        pytest.skip("numpy's cos / sin are not the C library's here: the kernels use numpy's")
    for context in (threads.limited_kernel_threads(1), threads.forced_parallel()):
        with context:
            for a, b in zip(_all(robot, errors, poses, measured, tool), want):
                assert np.array_equal(a, b)


def test_the_trig_probe_compares_bits(monkeypatch):
    """A kernel whose cos differs from numpy's in the last bit is caught by the probe."""
    monkeypatch.setattr(dh_kernels, "_trig_ok", {})
    real = dh_kernels.link_terms
    monkeypatch.setattr(dh_kernels, "link_terms", lambda dh, e: np.nextafter(real(dh, e), np.inf))
    assert dh_kernels.trig_in_kernel(False) is False
    assert dh_kernels.trig_in_kernel(True) is False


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
