"""Batched FK against the simulator, IK round trips, nearest solutions, and bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_helpers import ARMS, env, expert_episode, kin, set_arm_joints

from gym_dcoda import rig
from lerobot_dcoda.robots.kinematics import IKConfig, StateError
from lerobot_dcoda.robots.poses import axis_angle_to_matrix, make_pose, pose_error, random_unit_vectors

HOME = np.array(rig.HOME_QPOS)
TOL = 1e-5  # m and rad (issue 3 item 2)


def test_fk_matches_simulator_on_random_configurations() -> None:
    e, k = env(), kin()
    rng = np.random.default_rng(0)
    for _ in range(25):
        q = {a: rng.uniform(-np.pi, np.pi, 6) for a in ARMS}
        state = set_arm_joints(e, q["left"], q["right"])
        poses = k.poses(state)
        for a in ARMS:
            checks = (
                ("camera", e.camera_pose(f"{a}_wrist")),
                ("end_effector", e.site_pose(e.pinch_site[a])),
                ("flange", e.site_pose(e.flange_site[a])),
            )
            for frame, truth in checks:
                pos, rot = pose_error(poses[a][frame][0], truth)
                assert pos < TOL and rot < TOL, (a, frame, pos, rot)


def test_fk_matches_simulator_over_a_scripted_episode() -> None:
    ep = expert_episode(0)
    cams = kin().camera_poses(ep["state"])  # float32 states, as stored in a dataset
    for a in ARMS:
        pos, rot = pose_error(cams[a], ep[f"cam_{a}"])
        assert pos.max() < TOL and rot.max() < TOL, (a, pos.max(), rot.max())


def _near_targets(rng: np.random.Generator, n: int, arm: str):
    ak = kin().arms[arm]
    q0 = np.clip(HOME + rng.normal(0.0, 0.2, (n, 6)), ak.lower, ak.upper)
    e0 = ak.poses(q0, ("end_effector",))["end_effector"]
    d = random_unit_vectors(rng, n) * rng.uniform(0.0, 0.02, (n, 1))
    rot = axis_angle_to_matrix(random_unit_vectors(rng, n) * rng.uniform(0.0, 0.1, (n, 1)))
    return q0, e0 @ make_pose(rot, d)


def test_ik_round_trip() -> None:
    rng = np.random.default_rng(1)
    ak = kin().arms["left"]
    q0, target = _near_targets(rng, 300, "left")
    res = ak.ik(target, q0)
    assert res.success.mean() > 0.97
    reached = ak.poses(res.q, ("end_effector",))["end_effector"]
    pos, rot = pose_error(reached[res.success], target[res.success])
    assert pos.max() < 1e-3 and rot.max() < 1e-2
    np.testing.assert_allclose(pos, res.pos_err[res.success], atol=1e-12)
    # exact round trip: FK of known joints, IK back from a nearby seed
    q_true = np.clip(HOME + rng.normal(0.0, 0.2, (50, 6)), ak.lower, ak.upper)
    e_true = ak.poses(q_true, ("camera",))["camera"]
    back = ak.ik(e_true, q_true + rng.normal(0.0, 0.05, q_true.shape), frame="camera")
    assert back.success.all()
    np.testing.assert_allclose(back.q, q_true, atol=1e-4)


def test_ik_picks_the_solution_nearest_the_seed() -> None:
    ak = kin().arms["right"]
    q = HOME.copy()
    q[5] = np.pi - 0.01  # wrist_3 near +pi: the target is also reached at -pi - 0.01 + 2 pi...
    target = ak.poses(q[None], ("end_effector",))["end_effector"]
    seed = q.copy()
    seed[5] += 0.05  # ... and the seed sits across +pi
    res = ak.ik(target, seed[None])
    assert res.success[0]
    assert np.abs(res.q[0] - seed).max() < 0.1
    # a seed 2 pi away in wrist_3 comes back near that seed, not near the original angle
    seed2 = q.copy()
    seed2[5] -= 2 * np.pi
    res2 = ak.ik(target, seed2[None])
    assert res2.success[0] and abs(res2.q[0, 5] - seed2[5]) < 1e-3


def test_ik_along_an_episode_has_no_branch_flips() -> None:
    """Solving every frame's (slightly moved) pose from its own joints never jumps elbow or wrist."""
    ep = expert_episode(0)
    k = kin()
    ee = k.end_effector_poses(ep["state"])
    shift = make_pose(None, np.array([0.0, 0.0, 0.01]))
    res = k.ik({a: shift @ ee[a] for a in ARMS}, ep["state"])
    for a, idx in (("left", slice(0, 6)), ("right", slice(7, 13))):
        assert res[a].success.all()
        assert np.abs(res[a].q - ep["state"][:, idx]).max() < 0.2
        assert np.abs(np.diff(res[a].q, axis=0)).max() < 0.3


def test_unreachable_targets_are_reported_not_raised() -> None:
    ak = kin().arms["left"]
    far = ak.poses(HOME[None])["end_effector"].copy()
    far[0, :3, 3] += [5.0, 0.0, 0.0]
    res = ak.ik(far, HOME[None], config=IKConfig(max_iters=15, restarts=1))
    assert not res.success[0]
    assert res.reason[0]
    np.testing.assert_allclose(res.q[0], HOME)  # infeasible -> the seed, never a half-solved pose
    assert res.pos_err[0] > 1.0


def test_bad_states_raise_clear_errors() -> None:
    k = kin()
    with pytest.raises(StateError, match=r"expects \(\.\.\., 14\)"):
        k.camera_poses(np.zeros((3, 12)))
    bad = np.zeros((4, 14))
    bad[2, 3] = np.nan
    with pytest.raises(StateError, match=r"NaN/inf in 1 frame\(s\) \(first: \[2\]\)"):
        k.camera_poses(bad)
    with pytest.raises(StateError, match="NaN"):
        k.arms["left"].ik(np.eye(4)[None], np.full((1, 6), np.nan))
    with pytest.raises(ValueError, match="frame must be one of"):
        k.arms["left"].ik(np.eye(4)[None], HOME[None], frame="elbow")


def test_fk_matches_camera_poses_recorded_in_a_lerobot_dataset(lift_ball_dataset) -> None:
    """The dataset path: pick the profile from the dataset's robot_type, FK its stored observation.state,
    and compare with the simulator's wrist-camera poses stored next to it (sim.camera_pose.*)."""
    import json
    from pathlib import Path

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_dcoda.robots.kinematics import BimanualKinematics
    from lerobot_dcoda.robots.profile import profile_for_robot_type, profile_from_rig_description, profiles_equal

    ds = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    prof = profile_for_robot_type(ds.meta.robot_type)
    rig_meta = json.loads((Path(lift_ball_dataset.root) / "meta" / "dcoda_rig.json").read_text())
    assert profiles_equal(prof, profile_from_rig_description(rig_meta, prof.description)) == []
    cols = ds.hf_dataset.select_columns(["observation.state", *(f"sim.camera_pose.{a}_wrist" for a in ARMS)])
    state = np.asarray(cols["observation.state"], dtype=np.float64)
    cams = BimanualKinematics(prof).camera_poses(state)
    for a in ARMS:
        recorded = np.asarray(cols[f"sim.camera_pose.{a}_wrist"], dtype=np.float64).reshape(-1, 4, 4)
        pos, rot = pose_error(cams[a], recorded)
        # poses are stored as float32: allow its rounding (~1e-7) on top of the 1e-5 budget
        assert pos.max() < TOL and rot.max() < TOL, (a, pos.max(), rot.max())
