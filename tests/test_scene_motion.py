"""The other arm's motion from the robot model (``synthesis.scene_motion``, ``robots.geometry``).

Measured against the simulator itself on a recorded lift-ball episode: the kinematic labels must find the
pixels the simulator's segmentation says belong to the other arm, and the warp that moves them must come
closer to the true re-render (the ``oracle``) than the static warp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lerobot_dcoda.robots.geometry import ArmGeometry
from lerobot_dcoda.robots.kinematics import BimanualKinematics
from lerobot_dcoda.robots.profile import ProfileError, load_profile
from lerobot_dcoda.synthesis.scene_motion import KinematicSceneMotion

PROFILE = "dcoda_bimanual_ur5e"


def test_link_geometry_agrees_with_the_kinematics_used_for_relabelling() -> None:
    """MuJoCo's posing of the model's capsules and pytorch-kinematics' FK are one arm, not two."""
    prof = load_profile(PROFILE)
    kin = BimanualKinematics(prof)
    rng = np.random.default_rng(0)
    for arm in prof.arms:
        geo = ArmGeometry(arm, prof.resolve_model_path(arm))
        q = rng.uniform(-1.5, 1.5, (5, len(arm.joint_names)))
        poses, shapes = geo.posed(q)
        np.testing.assert_allclose(poses[:, -1], kin.arms[arm.name].poses(q)["flange"], atol=1e-6)  # a micrometre
        np.testing.assert_array_equal(geo.body_poses(q), poses)
        # the tool capsule ends at the end effector (the fingertips), the base is far outside every capsule
        ee = kin.arms[arm.name].poses(q)["end_effector"]
        assert np.abs(shapes.distance(ee[:, None, :3, 3])[..., -1]).max() < 1e-6  # a micrometre
        beyond = ee[:, None, :3, 3] + 0.01 * ee[:, None, :3, 2]  # 1 cm past the fingertips, along the tool
        assert (shapes.distance(beyond)[..., -1] > 0.009).all()
        far = np.asarray(arm.base_pose)[None, None, :3, 3] + np.array(
            [0.0, 0.0, -2.0]
        )  # beyond the reach (~1.0 m with the tool)
        assert (shapes.distance(np.repeat(far, 5, 0)).min(axis=-1) > 0.5).all()


def test_a_model_without_link_capsules_is_refused_with_the_way_out() -> None:
    prof = load_profile("aloha_viperx_gym_sim")  # gym-aloha's model files: scripts/setup.sh installs them
    with pytest.raises(ProfileError, match="scene-motion none"):
        KinematicSceneMotion(prof)


@pytest.fixture(scope="module")
def lift_ball_pairs(lift_ball_dataset):
    """Relabelled pairs of a recorded lift-ball episode with the oracle's true target views."""
    import gym_dcoda
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.perturb.config import PerturbConfig
    from lerobot_dcoda.perturb.relabel import relabel_episode
    from lerobot_dcoda.robots.poses import pose_error
    from lerobot_dcoda.synthesis import SynthesisBatch, make_synthesizer, sim_context_from_relabel
    from lerobot_dcoda.synthesis.masks import segmentation_gripper_masks

    prof = load_profile(PROFILE)
    kin = BimanualKinematics(prof)
    arms = prof.arm_names
    src = open_source(lift_ball_dataset.repo_id, Path(lift_ball_dataset.root))
    ep = src.read_episode(src.episode_indices[0])
    size = src.meta.features["observation.images.left_wrist"]["shape"][0]
    env = gym_dcoda.make_env("coordinated_lift_ball", wrist_size=size, depth=True)
    state, action = ep.state.astype(np.float64), ep.action.astype(np.float64)
    sim_state = ep.frames["sim.state"].astype(np.float64)
    rel = relabel_episode(kin, state, action, ep.frames["sim.contact"] > 0.5, PerturbConfig(), ep.episode_index)
    rows = np.flatnonzero(rel.augmented)
    oracle = make_synthesizer("oracle")
    cam = kin.camera_poses(rel.state[rows])
    err = np.max([pose_error(cam[a], rel.camera_pose[a][rows])[0] for a in arms], axis=0)
    rows = rows[err <= oracle.config.pos_tol]
    assert len(rows) >= 5
    images = {a: (ep.left_rgb if a == "left" else ep.right_rgb)[rows] for a in arms}
    depth = {a: (ep.left_depth if a == "left" else ep.right_depth)[rows] for a in arms}
    intr = {a: prof.arm(a).wrist_camera.intrinsics for a in arms}
    ctx = sim_context_from_relabel(env, rel, rows, sim_state, prof)
    pert = {a: rel.camera_perturbation[a][rows] for a in arms}
    truth = oracle(SynthesisBatch(images, pert, dict(intr), depth=dict(depth), sim=ctx))
    fixed = segmentation_gripper_masks(env, sim_state[rows], arms, with_objects=ctx.object_shift.any(axis=1))
    labels, motions = KinematicSceneMotion(prof)(
        depth,
        intr,
        {a: rel.source_camera_pose[a][rows] for a in arms},
        {a: state[rows][:, prof.arm(a).state_indices] for a in arms},
        {a: rel.state[rows][:, prof.arm(a).state_indices] for a in arms},
        fixed,
    )
    yield {
        "env": env,
        "ctx": ctx,
        "batch": lambda **kw: SynthesisBatch(
            dict(images), dict(pert), dict(intr), depth=dict(depth), gripper_masks=dict(fixed), **kw
        ),
        "truth": truth,
        "labels": labels,
        "motions": motions,
        "fixed": fixed,
        "arms": arms,
    }
    env.close()


def test_kinematic_labels_find_the_other_arm_the_simulator_segments(lift_ball_pairs) -> None:
    from lerobot_dcoda.synthesis.oracle import sim_part_motion

    p = lift_ball_pairs
    seg, seg_motion = sim_part_motion(p["ctx"], p["arms"])
    ious = []
    for a in p["arms"]:
        for i in range(len(seg[a])):
            mot = seg_motion[a][i]
            moved = [b for b in range(len(mot)) if np.abs(mot[b] - np.eye(4)).max() > 1e-4]
            truth = np.isin(seg[a][i], moved) & ~p["fixed"][a][i]
            found = p["labels"][a][i] > 0
            if truth.sum() > 200:  # the other arm is in view
                ious.append((truth & found).sum() / (truth | found).sum())
            # label 0 is the static scene, and the own gripper is never labelled
            np.testing.assert_allclose(p["motions"][a][i][0], np.eye(4), atol=1e-12)
            assert not found[p["fixed"][a][i]].any()
    assert len(ious) >= 3, "the recorded episode should show the other arm in several views"
    assert np.median(ious) > 0.85


def test_moving_the_other_arm_brings_the_warp_closer_to_the_true_view(lift_ball_pairs) -> None:
    from lerobot_dcoda.synthesis import make_synthesizer
    from lerobot_dcoda.synthesis.metrics import psnr

    p = lift_ball_pairs
    warp = make_synthesizer("warp")

    def score(batch) -> float:
        out = warp(batch)
        return float(
            np.median(
                [psnr(out.images[a][i], p["truth"].images[a][i]) for a in p["arms"] for i in range(len(out.images[a]))]
            )
        )

    static = score(p["batch"]())
    moving = score(p["batch"](part_labels=p["labels"], part_motions=p["motions"]))
    assert moving > static + 1.0, (static, moving)


def test_dmd_ignores_the_other_arm_and_dcoda_uses_it(lift_ball_pairs) -> None:
    """dmd is per-arm by definition (no knowledge of the other arm's perturbation); dcoda is joint."""
    from lerobot_dcoda.synthesis import make_synthesizer

    p = lift_ball_pairs
    plain = p["batch"]()
    moved = p["batch"](part_labels=p["labels"], part_motions=p["motions"])
    seen = np.flatnonzero([(p["labels"]["left"][i] > 0).sum() > 200 for i in range(len(p["labels"]["left"]))])[:3]
    assert len(seen)
    for name, changes in (("dmd", False), ("dcoda", True)):
        syn = make_synthesizer(name)
        assert syn.uses_scene_motion is changes
        a, b = syn(plain.take(seen)), syn(moved.take(seen))
        same = all(np.array_equal(a.images[k], b.images[k]) for k in p["arms"])
        assert same is not changes, name


def test_training_pairs_move_the_other_arm_to_its_target_frame_joints(lift_ball_dataset) -> None:
    """train-model's pairs (t -> t+δ) warped with the other arm moved by its recorded joints come closer to the
    real target frame than the static warp, where the other arm is in view (no simulator needed)."""
    from lerobot_dcoda.models.data import load_frames, relative_poses, sample_pairs, warp_pairs
    from lerobot_dcoda.synthesis.metrics import psnr

    frames = load_frames([(lift_ball_dataset.repo_id, lift_ball_dataset.root)], holdout_episodes=1)
    assert frames.profile is not None and frames.joints is not None
    src, tgt = sample_pairs(frames, 5, 15, 1, np.random.default_rng(0))
    pick = np.random.default_rng(1).choice(len(src), size=min(40, len(src)), replace=False)
    src, tgt = src[pick], tgt[pick]
    pose = relative_poses(frames, src, tgt)
    scene = KinematicSceneMotion(frames.profile)
    static, _ = warp_pairs(frames, src, pose)
    moving, _ = warp_pairs(frames, src, pose, tgt, scene)
    labels, _ = scene(
        {a: frames.depth[a][src] for a in ("left", "right")},
        frames.intrinsics,
        {a: frames.camera[a][src] for a in ("left", "right")},
        {a: frames.joints[a][src] for a in ("left", "right")},
        {a: frames.joints[a][tgt] for a in ("left", "right")},
    )
    gains = []
    for j, a in enumerate(("left", "right")):
        for i in range(len(src)):
            if (labels[a][i] > 0).sum() > 300:
                truth = frames.rgb[a][tgt[i]]
                gains.append(psnr(moving[i, j], truth) - psnr(static[i, j], truth))
    assert len(gains) >= 5, "the sampled pairs should show the other arm in several views"
    assert np.median(gains) > 0.5, gains


def test_augment_resolves_scene_motion_per_synthesizer_depth_and_model(caplog) -> None:
    """auto: on for warp / dcoda with depth and capsules; off for dmd (per arm), without depth, and (with a
    warning) for a model without capsules, where kinematic is an error."""
    from lerobot_dcoda.configs import AugmentConfig
    from lerobot_dcoda.synthesis import make_synthesizer
    from lerobot_dcoda.transform import DCodaTransform

    ur5e = load_profile(PROFILE)
    warp, dmd = make_synthesizer("warp"), make_synthesizer("dmd")
    auto = DCodaTransform(AugmentConfig(scene_motion="auto"))
    assert isinstance(auto._scene_motion(ur5e, warp, True), KinematicSceneMotion)
    assert auto._scene_motion(ur5e, warp, False) is None
    assert auto._scene_motion(ur5e, dmd, True) is None
    assert DCodaTransform(AugmentConfig(scene_motion="none"))._scene_motion(ur5e, warp, True) is None
    aloha = load_profile("aloha_viperx_gym_sim")  # gym-aloha's model files: scripts/setup.sh installs them
    assert auto._scene_motion(aloha, warp, True) is None
    assert "scene motion off" in caplog.text
    with pytest.raises(ProfileError, match="capsule"):
        DCodaTransform(AugmentConfig(scene_motion="kinematic"))._scene_motion(aloha, warp, True)
