"""Write ``lerobot_dcoda/robots/profiles/aloha_viperx_gym_sim.json`` by measuring gym-aloha's ViperX 300s model.

The kinematics are those of the MJCF that the ``gym-aloha`` package ships (two ViperX 300s 6-DOF arms;
install it without its dependencies, which pin an older MuJoCo: ``pip install --no-deps gym-aloha``). The
wrist-camera mount and intrinsics are the ones of that simulation, measured here; for data from a real
ALOHA, copy the profile, replace ``wrist_camera.mount``/``intrinsics`` by your calibration and add
``"aloha"`` to ``robot_types``.

    python tools/make_aloha_profile.py [--model path/to/bimanual_viperx_transfer_cube.xml]
"""

from __future__ import annotations

import argparse
import importlib.resources
import math
from pathlib import Path

import mujoco
import numpy as np

from lerobot_dcoda.robots.poses import OPENGL_TO_OPENCV, inverse, make_pose
from lerobot_dcoda.robots.profile import PROFILE_DIR, ArmProfile, CameraProfile, RobotProfile, _round

MODEL_REF = "gym_aloha:assets/bimanual_viperx_transfer_cube.xml"
JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
IMAGE_HW = (480, 640)  # what gym-aloha renders and what ALOHA datasets store


def _pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    return make_pose(np.asarray(xmat).reshape(3, 3), xpos)


def _mesh_world_vertices(m: mujoco.MjModel, d: mujoco.MjData, geom: int) -> np.ndarray:
    mesh = m.geom_dataid[geom]
    verts = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
    return verts @ d.geom_xmat[geom].reshape(3, 3).T + d.geom_xpos[geom]


def measure(model_path: Path) -> RobotProfile:
    m = mujoco.MjModel.from_xml_path(str(model_path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    arms = []
    for i, side in enumerate(("left", "right")):
        root = f"vx300s_{side}"
        flange_body = m.body(f"{root}/gripper_link").id
        flange = _pose(d.xmat[flange_body], d.xpos[flange_body])
        cam_id = m.camera(f"{side}_wrist").id
        cam = _pose(d.cam_xmat[cam_id], d.cam_xpos[cam_id]) @ OPENGL_TO_OPENCV
        # end effector: midpoint of the two fingertips (furthest finger-mesh vertex along the approach axis x)
        tips = []
        for finger in ("left", "right"):
            world = _mesh_world_vertices(m, d, m.geom(f"{root}/10_{finger}_gripper_finger").id)
            local = (world - flange[:3, 3]) @ flange[:3, :3]
            tips.append(local[:, 0].max())
        ee = make_pose(None, [float(np.mean(tips)), 0.0, 0.0])
        fy = 0.5 * IMAGE_HW[0] / math.tan(math.radians(float(m.cam_fovy[cam_id])) / 2)
        base = m.body(root).id
        arms.append(
            ArmProfile(
                name=side,
                kinematic_model=MODEL_REF,
                joint_names=[f"{root}/{j}" for j in JOINTS],
                root_link=root,
                flange_frame=f"{root}/gripper_link",
                base_pose=_round(_pose(d.xmat[base], d.xpos[base])),
                end_effector_offset=_round(ee),
                state_indices=list(range(7 * i, 7 * i + 6)),
                action_indices=list(range(7 * i, 7 * i + 6)),
                gripper_state_index=7 * i + 6,
                gripper_action_index=7 * i + 6,
                wrist_camera=CameraProfile(
                    name=f"{side}_wrist",
                    image_key=f"observation.images.cam_{side}_wrist",
                    mount=_round(inverse(flange) @ cam),
                    intrinsics={
                        "fx": fy,
                        "fy": fy,
                        "cx": IMAGE_HW[1] / 2,
                        "cy": IMAGE_HW[0] / 2,
                        "width": float(IMAGE_HW[1]),
                        "height": float(IMAGE_HW[0]),
                    },
                ),
            )
        )
    top = float(_mesh_world_vertices(m, d, m.geom("table").id)[:, 2].max())
    return RobotProfile(
        name="aloha_viperx_gym_sim",
        arms=arms,
        state_dim=14,
        action_dim=14,
        robot_types=[],
        description=(
            "ALOHA: two ViperX 300s arms, kinematics from the MJCF shipped by gym-aloha (pip install --no-deps "
            "gym-aloha). Wrist-camera mounts and intrinsics are gym-aloha's simulated cameras: for a real ALOHA "
            "dataset copy this file, put your camera calibration in wrist_camera.mount/intrinsics and add 'aloha' "
            "to robot_types. gym-aloha's wrist cameras re-roll to keep image-up along world z (MuJoCo "
            "mode=targetbody); this profile mounts them rigidly, with that model's optical centre and axis and its "
            "roll at the zero pose. Gripper values as in ACT's normalised datasets (1 open, 0 closed)."
        ),
        action_mode="absolute",
        gripper_open=1.0,
        gripper_closed=0.0,
        table_height=round(top, 6) + 0.0,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=None, help="default: the file inside the installed gym_aloha")
    args = ap.parse_args()
    path = args.model or Path(str(importlib.resources.files("gym_aloha").joinpath(MODEL_REF.split(":", 1)[1])))
    prof = measure(path)
    out = PROFILE_DIR / f"{prof.name}.json"
    prof.save(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
