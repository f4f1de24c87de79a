"""The bundled ALOHA (ViperX 300s) profile: FK against gym-aloha's MuJoCo model, IK round trip.

The model file comes from the ``gym-aloha`` package, installed without its dependencies by
``scripts/setup.sh`` (its requirements pin mujoco < 3.9): the FK / IK check requires it (a missing install fails
loudly instead of skipping); the profile check also covers the error a user without it gets.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from lerobot_dcoda.robots.poses import OPENGL_TO_OPENCV, make_pose, pose_error
from lerobot_dcoda.robots.profile import ProfileError, load_profile

NAME = "aloha_viperx_gym_sim"
HAVE_GYM_ALOHA = importlib.util.find_spec("gym_aloha") is not None


def test_aloha_profile_is_valid_and_not_auto_matched() -> None:
    prof = load_profile(NAME)
    assert prof.state_dim == 14 and [a.name for a in prof.arms] == ["left", "right"]
    assert prof.arm("right").state_indices == [7, 8, 9, 10, 11, 12]
    assert prof.robot_types == []  # sim camera mounts: a real "aloha" dataset must not pick it silently
    if not HAVE_GYM_ALOHA:
        with pytest.raises(ProfileError, match="gym_aloha"):
            prof.resolve_model_path(prof.arms[0])


def test_aloha_fk_matches_gym_aloha_and_ik_round_trips() -> None:
    """FK of the profile equals gym-aloha's MuJoCo model at random joint configurations; IK reaches 1 cm offsets."""
    import mujoco

    from lerobot_dcoda.robots.kinematics import BimanualKinematics

    kin = BimanualKinematics(NAME)
    prof = kin.profile
    m = mujoco.MjModel.from_xml_path(str(prof.resolve_model_path(prof.arms[0])))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for _ in range(10):
        state = np.zeros(14)
        for arm in prof.arms:
            ak = kin.arms[arm.name]
            q = rng.uniform(ak.lower, ak.upper)
            state[arm.state_indices] = q
            for name, v in zip(arm.joint_names, q, strict=True):
                d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
        mujoco.mj_forward(m, d)
        poses = kin.poses(state)
        for arm in prof.arms:
            b = m.body(arm.flange_frame).id
            pos, rot = pose_error(poses[arm.name]["flange"][0], make_pose(d.xmat[b].reshape(3, 3), d.xpos[b]))
            assert pos < 1e-5 and rot < 1e-5, (arm.name, pos, rot)
            # gym-aloha's wrist cameras are mode="targetbody": optical centre and axis are rigid on the gripper,
            # but MuJoCo re-rolls them to keep image-up along world z. The profile mounts them rigidly (as on
            # the real robot), so the centre and the optical axis are compared.
            c = m.camera(arm.wrist_camera.name).id
            cam = make_pose(d.cam_xmat[c].reshape(3, 3), d.cam_xpos[c]) @ OPENGL_TO_OPENCV
            fk = poses[arm.name]["camera"][0]
            assert np.linalg.norm(fk[:3, 3] - cam[:3, 3]) < 1e-5
            assert np.arccos(np.clip(fk[:3, 2] @ cam[:3, 2], -1.0, 1.0)) < 1e-5
    ak = kin.arms["left"]
    q0 = np.clip(rng.normal(0.0, 0.3, (100, 6)), ak.lower + 0.1, ak.upper - 0.1)
    target = ak.poses(q0, ("end_effector",))["end_effector"] @ make_pose(None, [0.0, 0.0, 0.01])
    res = ak.ik(target, q0)
    assert res.success.mean() > 0.95
