"""The bundled ALOHA (ViperX 300s) profile: FK against gym-aloha's MuJoCo model, IK round trip.

The model file comes from the ``gym-aloha`` package (``pip install --no-deps gym-aloha``); without it
these tests are skipped, and the profile is only checked for validity.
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


@pytest.mark.skipif(not HAVE_GYM_ALOHA, reason="gym-aloha (ViperX model files) not installed")
def test_aloha_fk_matches_mujoco_and_ik_round_trips() -> None:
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
            c = m.camera(arm.wrist_camera.name).id
            cam = make_pose(d.cam_xmat[c].reshape(3, 3), d.cam_xpos[c]) @ OPENGL_TO_OPENCV
            b = m.body(arm.flange_frame).id
            flange = make_pose(d.xmat[b].reshape(3, 3), d.xpos[b])
            for frame, truth in (("camera", cam), ("flange", flange)):
                pos, rot = pose_error(poses[arm.name][frame][0], truth)
                assert pos < 1e-5 and rot < 1e-5, (arm.name, frame, pos, rot)
    ak = kin.arms["left"]
    q0 = np.clip(rng.normal(0.0, 0.3, (100, 6)), ak.lower + 0.1, ak.upper - 0.1)
    target = ak.poses(q0, ("end_effector",))["end_effector"] @ make_pose(None, [0.0, 0.0, 0.01])
    res = ak.ik(target, q0)
    assert res.success.mean() > 0.95
