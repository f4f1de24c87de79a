"""Check the bundled ALOHA profile against gym-aloha's MuJoCo model (FK equality, IK round trip).

Needs gym-aloha's model files: ``pip install --no-deps gym-aloha``; then ``python tools/check_aloha_profile.py``.
"""

from __future__ import annotations

import numpy as np

from lerobot_dcoda.robots.poses import OPENGL_TO_OPENCV, make_pose, pose_error

NAME = "aloha_viperx_gym_sim"


def main() -> None:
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
            pos, rot = pose_error(poses[arm.name]["flange"][0], flange)
            assert pos < 1e-5 and rot < 1e-5, (arm.name, pos, rot)
            # gym-aloha's wrist cameras are mode="targetbody": their optical centre and axis are rigid on the
            # gripper, but MuJoCo re-rolls them to keep image-up along world z. The profile mounts them
            # rigidly (as on the real robot), so compare the centre and the optical axis only.
            fk = poses[arm.name]["camera"][0]
            assert np.linalg.norm(fk[:3, 3] - cam[:3, 3]) < 1e-5
            axis_err = np.arccos(np.clip(fk[:3, 2] @ cam[:3, 2], -1.0, 1.0))
            assert axis_err < 1e-5, (arm.name, axis_err)
    ak = kin.arms["left"]
    q0 = np.clip(rng.normal(0.0, 0.3, (100, 6)), ak.lower + 0.1, ak.upper - 0.1)
    target = ak.poses(q0, ("end_effector",))["end_effector"] @ make_pose(None, [0.0, 0.0, 0.01])
    res = ak.ik(target, q0)
    assert res.success.mean() > 0.95


if __name__ == "__main__":
    main()
    print("ALOHA profile: FK and IK checks passed")
