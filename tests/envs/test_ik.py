"""The posture solutions: two IK solutions chosen by the target alone, checked against the
forward kinematics and against a plain numpy re-implementation of the same solver."""

from __future__ import annotations

import numpy as np
import pytest

from ivspec.envs.panda import BatchedPandaReach
from ivspec.envs.panda.constants import N_ACTIVE, joint_limits_deg
from ivspec.envs.panda.ik import ELBOW_DEG, ITERATIONS, posture_configurations
from ivspec.envs.panda.kinematics import forward_kinematics_numpy


def _flange(q_deg: np.ndarray) -> np.ndarray:
    return forward_kinematics_numpy(np.radians(q_deg))[0]


def _numpy_postures(target: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The documented algorithm, vectorised over targets with numpy and its own Jacobian:
    ``(q, miss)`` of the facing posture, then of the mirrored one."""
    lo, hi = (np.asarray(v) for v in joint_limits_deg("paper"))
    n = len(target)
    azimuth = np.degrees(np.arctan2(target[:, 1], target[:, 0]))
    results = []
    for sign in (1.0, -1.0):
        home = np.zeros((n, 7))
        facing = azimuth if sign > 0 else np.where(azimuth > 0, azimuth - 180, azimuth + 180)
        home[:, 0] = np.clip(facing, lo[0], hi[0])
        home[:, 3] = np.clip(-sign * ELBOW_DEG, lo[3], hi[3])
        q = home.copy()
        q[:, 1] = np.clip(20.0 * sign, lo[1], hi[1])
        h = 1e-3
        for _ in range(ITERATIONS):
            p = _flange(q)
            jac = np.empty((n, 3, N_ACTIVE))
            for j in range(N_ACTIVE):
                moved = q.copy()
                moved[:, j] += np.degrees(h)
                jac[:, :, j] = (_flange(moved) - p) / h
            jt = jac.transpose(0, 2, 1)
            inv = np.linalg.inv(jac @ jt + 0.02**2 * np.eye(3))
            pull = 0.05 * np.radians(home[:, :N_ACTIVE] - q[:, :N_ACTIVE])
            rhs = (target - p) - (jac @ pull[..., None])[..., 0]
            step = pull + (jt @ (inv @ rhs[..., None]))[..., 0]
            q[:, :N_ACTIVE] = np.clip(
                q[:, :N_ACTIVE] + np.clip(np.degrees(step), -10, 10), lo[:N_ACTIVE], hi[:N_ACTIVE]
            )
        results.append((q, np.linalg.norm(_flange(q) - target, axis=1)))
    return results


def _targets(n: int, seed: int) -> np.ndarray:
    env = BatchedPandaReach(n, seed=seed)
    env.reset()
    return env.target_position


def test_posture_solutions_reach_the_environments_targets():
    target = _targets(300, seed=11)
    q_f, miss_f, q_m, miss_m = posture_configurations(target)
    lo, hi = joint_limits_deg("paper")
    for q, miss in ((q_f, miss_f), (q_m, miss_m)):
        assert np.all((q >= np.array(lo) - 1e-9) & (q <= np.array(hi) + 1e-9))
        np.testing.assert_allclose(np.linalg.norm(_flange(q) - target, axis=1), miss, atol=1e-9)
    nearer = np.minimum(miss_f, miss_m)
    assert (nearer <= 0.002).mean() >= 0.9
    assert (nearer <= 0.05).mean() >= 0.99


def test_the_postures_depend_on_the_target_alone():
    target = _targets(8, seed=2)
    batch = posture_configurations(target)
    one_by_one = [posture_configurations(t[None]) for t in target[::-1]]
    for k in range(4):
        np.testing.assert_array_equal(batch[k], np.concatenate([o[k] for o in one_by_one])[::-1])


def test_the_kernel_agrees_with_a_numpy_reimplementation():
    target = _targets(40, seed=7)
    q_f, _, q_m, _ = posture_configurations(target)
    (np_f, _), (np_m, _) = _numpy_postures(target)
    np.testing.assert_allclose(q_f, np_f, atol=1e-6)
    np.testing.assert_allclose(q_m, np_m, atol=1e-6)


def test_one_target_and_bad_shapes():
    target = _targets(1, seed=4)
    one = posture_configurations(target[0])
    for k in range(4):
        np.testing.assert_array_equal(one[k], posture_configurations(target)[k])
    for bad in (np.zeros((3, 2)), np.zeros(6), np.zeros((2, 3, 1))):
        with pytest.raises(ValueError, match="shape"):
            posture_configurations(bad)


def test_the_mirrored_solutions_turn_joint_1_away_from_the_target():
    env = BatchedPandaReach(200, seed=5)
    env.reset()
    targets = env.target_position
    _, _, q_m, _ = posture_configurations(targets)
    azimuth = np.degrees(np.arctan2(targets[:, 1], targets[:, 0]))
    turned = np.abs((q_m[:, 0] - azimuth + 180) % 360 - 180)
    assert np.median(turned) > 90


def test_nearer_posture_distance_follows_the_arm():
    from ivspec.train.shaping import joint_distance, nearer_posture_distance

    facing, mirrored = np.zeros((2, 6)), np.full((2, 6), 60.0)
    q = np.array([[10.0] * 6, [50.0] * 6])
    zero = np.zeros(2)
    d = nearer_posture_distance(q, facing, mirrored, zero, zero, 0.0, 3000.0)
    np.testing.assert_array_equal(d, [60.0, 60.0])  # each row nearer a different posture
    # a miss is charged: 1 cm at 3000 deg/m is 30 degrees
    d = nearer_posture_distance(q, facing, mirrored, np.array([0.01, 0.0]), zero, 30.0, 3000.0)
    np.testing.assert_allclose(
        d[0], min(joint_distance(q[:1], 30.0)[0] + 30.0, joint_distance(q[:1] - 60.0, 30.0)[0])
    )
