"""LeRobot feature specs for datasets recorded in the gym_dcoda simulator.

Two groups, kept apart on purpose:

* what a real bimanual dataset has: ``observation.images.{left_wrist,right_wrist,front}``,
  optional wrist depth maps (LeRobot's native depth features, ``info.is_depth_map``),
  ``observation.state`` and ``action`` (14 joint values, flat ``left_*`` / ``right_*`` names);
* ``sim.*``: ground truth only a simulator knows (per-arm gripper-object contact at any physics
  substep of the control step that led to the frame, the
  wrist cameras' world poses, the full physics state). Policies ignore these keys
  (LeRobot only feeds ``observation.*`` and ``action`` to a policy); the D-CODA benchmarks
  use them to score contact detection and to re-render a frame from a perturbed camera.
"""

from __future__ import annotations

from typing import Any

import numpy as np

IMAGE_NAMES = ["height", "width", "channels"]
WRISTS = ("left_wrist", "right_wrist")


def depth_key(camera: str) -> str:
    return f"observation.images.{camera}_depth"


def sim_features(
    state_names: list[str], wrist_size: int, front_size: int, depth: bool, video: bool, sim_state_dim: int | None
) -> dict[str, dict[str, Any]]:
    kind = "video" if video else "image"
    feats: dict[str, dict[str, Any]] = {}
    for cam, size in (("left_wrist", wrist_size), ("right_wrist", wrist_size), ("front", front_size)):
        if size == 0:  # front_size 0: no front camera
            continue
        feats[f"observation.images.{cam}"] = {"dtype": kind, "shape": (size, size, 3), "names": IMAGE_NAMES}
    if depth:
        for cam in WRISTS:
            feats[depth_key(cam)] = {
                "dtype": kind,
                "shape": (wrist_size, wrist_size, 1),
                "names": IMAGE_NAMES,
                "info": {"is_depth_map": True},
            }
    feats["observation.state"] = {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)}
    feats["action"] = {"dtype": "float32", "shape": (len(state_names),), "names": list(state_names)}
    if sim_state_dim is not None:
        feats["sim.contact"] = {"dtype": "float32", "shape": (2,), "names": ["left", "right"]}
        for cam in WRISTS:
            feats[f"sim.camera_pose.{cam}"] = {
                "dtype": "float32",
                "shape": (16,),
                "names": [f"T{r}{c}" for r in range(4) for c in range(4)],
            }
        feats["sim.state"] = {"dtype": "float32", "shape": (sim_state_dim,), "names": None}
    return feats


def frame_from_env(env, obs: dict, action: np.ndarray, task: str, depth: bool, sim_truth: bool) -> dict[str, Any]:
    """One LeRobot frame: the observation *before* ``action`` was applied, and that action."""
    # every camera the env renders (no front camera when it was made with front_size=0)
    frame: dict[str, Any] = {f"observation.images.{c}": img for c, img in obs["pixels"].items()}
    if depth:
        for cam in WRISTS:
            frame[depth_key(cam)] = obs["depth"][cam]
    frame["observation.state"] = np.asarray(obs["agent_pos"], np.float32)
    frame["action"] = np.asarray(action, np.float32)
    frame["task"] = task
    if sim_truth:
        touch = env.step_contact()
        frame["sim.contact"] = np.array([touch["left"], touch["right"]], np.float32)
        for cam in WRISTS:
            frame[f"sim.camera_pose.{cam}"] = env.camera_pose(cam).astype(np.float32).ravel()
        frame["sim.state"] = env.sim_state().astype(np.float32)
    return frame
