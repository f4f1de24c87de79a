"""Gripper masks rendered from the rig's gripper model vs the simulator's own segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_dcoda.contacts.masks import GripperMasks
from lerobot_dcoda.robots.profile import load_profile
from lerobot_dcoda.synthesis.masks import gripper_masks_for, mask_iou, segmentation_gripper_masks


def test_rendered_masks_match_the_simulators_segmentation(tmp_path) -> None:
    """Recorded push-block frames (fingers open, then closed and pushing the block, which hides part of them):
    the rendered mask of each frame's opening, refined by its depth, is the gripper the simulator itself sees.
    (The fixed-mount estimate scores a median IoU of ~0.4 here: the table under the gripper stays put too.)"""
    import gym_dcoda
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.dataset.record import record

    cfg = RecordConfig(task="push_block", num_episodes=1, repo_id="local/test_push_block", root=str(tmp_path / "pb"))
    record(cfg)
    src = open_source(cfg.repo_id, cfg.root)
    prof = load_profile("dcoda_bimanual_ur5e")
    masks = gripper_masks_for(prof, 128, [], True, "render")
    assert masks is not None and masks.source == "render"
    ep = src.read_episode(0)
    rows = np.arange(0, len(ep), 3)
    env = gym_dcoda.make_env("push_block", wrist_size=128, front_size=32, depth=True)
    try:
        truth = segmentation_gripper_masks(env, np.asarray(ep.frames["sim.state"], np.float64)[rows])
    finally:
        env.close()
    state = np.asarray(ep.state)
    openings = []
    for arm in ("left", "right"):
        g = state[rows, prof.arm(arm).gripper_state_index]
        openings.append(g)
        depth = np.asarray(ep.left_depth if arm == "left" else ep.right_depth)[rows]
        got = masks.for_frames(arm, g, len(rows), depth=depth)
        iou = np.array([mask_iou(got[i], truth[arm][i]) for i in range(len(rows))])
        assert np.median(iou) > 0.95, (arm, np.median(iou))  # measured 0.98 / 0.99
        assert iou.min() > 0.75, (arm, iou.min())  # measured 0.84: fingers squeezed against the block
    assert max(o.max() for o in openings) > 0.5, "the episode should close a gripper (else this tests one bin)"
    # the fingers' pixels grow as they close: the masks really depend on the opening
    area = masks.masks["left"].sum(axis=(1, 2))
    assert area[-1] > 1.5 * area[0]


def test_depth_drops_occluded_gripper_pixels() -> None:
    m = np.zeros((1, 4, 4), bool)
    m[0, 2:] = True
    masks = GripperMasks(
        np.array([0.0, 1.0]),
        {"left": m, "right": m},
        "render",
        {"left": [1], "right": [1]},
        depth={"left": np.where(m, 0.1, 0.0).astype(np.float32), "right": np.where(m, 0.1, 0.0).astype(np.float32)},
    )
    frame = np.full((1, 4, 4), 0.1, np.float32)
    frame[0, 3, 0] = 0.05  # an object 5 cm nearer than the finger hides that pixel
    got = masks.for_frames("left", np.zeros(1), 1, depth=frame)
    assert got.sum() == m.sum() - 1 and not got[0, 3, 0]
    assert masks.for_frames("left", np.zeros(1), 1).sum() == m.sum()  # without depth: the model's mask


def test_mask_modes_refuse_what_cannot_work() -> None:
    aloha = load_profile("aloha_viperx_gym_sim")
    with pytest.raises(ValueError, match="not the simulator's rig"):
        gripper_masks_for(aloha, 128, [], True, "render")
    with pytest.raises(ValueError, match="has none"):
        gripper_masks_for(aloha, 128, [], False, "mount")
    with pytest.raises(ValueError, match="must be one of"):
        gripper_masks_for(aloha, 128, [], True, "sam")
    assert gripper_masks_for(aloha, 128, [], False, "auto") is None  # RGB-only, no model: no masks
    assert gripper_masks_for(aloha, 128, [], True, "none") is None


def test_hybrid_masks_render_the_gripper_and_add_the_fixed_mount_on_contact_frames() -> None:
    """augment's default on the simulator's rig with depth: the exact render on contactless frames, where the
    fixed-mount estimate may take a steadily seen table for gripper; plus the estimate on contact-rich frames,
    where what stays put is what moves with the cameras. train-model (no contact per pair) gets the estimate."""
    from lerobot_dcoda.contacts.base import ContactInputs
    from lerobot_dcoda.synthesis.masks import ContactAwareMasks

    prof = load_profile("dcoda_bimanual_ur5e")
    rng = np.random.default_rng(0)
    t, size = 12, 128
    depth = rng.uniform(0.4, 1.0, size=(t, size, size)).astype(np.float32)  # a scene that changes every frame
    depth[:, :24, :24] = 0.1  # stays put in the corner (a held object, or a table the estimate takes)
    state = np.zeros((t, 14))  # fingers open throughout
    calib = [ContactInputs(state=state, action=state.copy(), depth={"left": depth, "right": depth.copy()})]
    masks = gripper_masks_for(prof, size, calib, True, "auto", contact_aware=True)
    assert isinstance(masks, ContactAwareMasks)
    fixed = gripper_masks_for(prof, size, calib, True, "auto")  # train-model
    assert isinstance(fixed, GripperMasks) and fixed.source == "depth" and fixed.masks["left"][0][:24, :24].all()
    contact = np.array([False, True, False, True])
    got = masks.for_frames("left", np.zeros(4), 4, contact=contact)
    render = masks.render.for_frames("left", np.zeros(4), 4)
    assert render[0].any() and not render[0][:24, :24].any(), "the rendered gripper should not reach that corner"
    assert (got[~contact] == render[~contact]).all()  # contactless: the render alone
    assert (got[contact] == (render[contact] | fixed.masks["left"][0])).all()  # contact: + the estimate
    assert (masks.for_frames("left", np.zeros(4), 4) == render).all()  # contact unknown: none
    with pytest.raises(ValueError, match="this caller has none"):
        gripper_masks_for(prof, size, calib, True, "hybrid")
    with pytest.raises(ValueError, match="has none"):
        gripper_masks_for(prof, size, calib, False, "hybrid", contact_aware=True)
    aloha = load_profile("aloha_viperx_gym_sim")
    with pytest.raises(ValueError, match="not the simulator's rig"):
        gripper_masks_for(aloha, size, calib, True, "hybrid", contact_aware=True)
    # another rig with depth: the estimate, contact-aware or not
    assert isinstance(gripper_masks_for(aloha, size, calib, True, "auto", contact_aware=True), GripperMasks)


def test_augment_refuses_an_unknown_mask_mode() -> None:
    from lerobot_dcoda.configs import AugmentConfig
    from lerobot_dcoda.transform import DCodaTransform

    with pytest.raises(ValueError, match="--gripper-masks must be one of"):
        DCodaTransform(AugmentConfig(repo_id="x", gripper_masks="sam2"))


def _held_scene(t: int = 12, size: int = 48, seed: int = 0):
    """A wrist view over a textured table that slides by 2 px a frame, the gripper at the bottom, and a
    grey box resting on the gripper (moves with the camera) on frames 3..10 (the contact run)."""
    rng = np.random.default_rng(seed)
    table = rng.integers(40, 220, size=(size, size + 2 * t, 3), dtype=np.uint8)
    rgb = np.stack([table[:, 2 * i : 2 * i + size] for i in range(t)])
    depth = np.full((t, size, size), 0.25, np.float32)  # the camera moves parallel to the table: depth constant
    gripper = np.zeros((t, size, size), bool)
    gripper[:, 40:, 16:32] = True
    rgb[gripper] = 20
    depth[gripper] = 0.08
    box = np.zeros((size, size), bool)
    box[28:40, 14:34] = True
    contact = np.zeros(t, bool)
    contact[3:11] = True
    for i in np.flatnonzero(contact):
        rgb[i][box] = 128
        depth[i][box] = 0.12
    return rgb, depth, gripper, box, contact


def test_held_object_masks_find_the_held_box_and_not_the_table() -> None:
    """The held box stays put in the view like the gripper; the table (depth constant too, as under a pushing
    gripper) slides through it and must not be taken for held (what the fixed-mount estimate gets wrong)."""
    from lerobot_dcoda.synthesis.masks import held_object_masks

    rgb, depth, gripper, box, contact = _held_scene()
    held = held_object_masks(depth, rgb, contact, gripper)
    assert not held[~contact].any()  # contactless frames: nothing is held
    for i in np.flatnonzero(contact):
        assert mask_iou(held[i] & ~gripper[i], box) > 0.95
    # a stable patch that does not touch the gripper (a far static object) is not held
    far = np.zeros_like(box)
    far[2:8, 2:8] = True
    rgb2, depth2 = rgb.copy(), depth.copy()
    rgb2[:, far] = 90
    held2 = held_object_masks(depth2, rgb2, contact, gripper)
    assert not (held2[:, far]).any()
    # beyond reach (the same box 0.5 m away): not held
    depth3 = depth.copy()
    depth3[:, box] = np.where(contact[:, None], 0.5, depth3[:, box])
    assert not (held_object_masks(depth3, rgb, contact, gripper)[:, box]).any()
    # the arms stand still (the table does not slide): nothing tells the box from the table, so nothing is held
    still = np.repeat(rgb[3:4], len(rgb), axis=0)
    assert not held_object_masks(np.repeat(depth[3:4], len(rgb), axis=0), still, contact, gripper).any()
    # a contact run shorter than min_frames: nothing
    short = np.zeros_like(contact)
    short[3:5] = True
    assert not held_object_masks(depth, rgb, short, gripper).any()


def test_held_object_masks_with_camera_poses_use_the_cameras_travel() -> None:
    """With forward-kinematics poses the evidence is the camera's travel, not the view's change: a pushed
    object filling the view (hardly any pixel changes) is still found while the camera moves, and a camera
    standing still gives nothing even when the view changes (something moving in front of it)."""
    from lerobot_dcoda.synthesis.masks import held_object_masks

    rgb, depth, gripper, box, contact = _held_scene()
    t = len(rgb)
    moving = np.repeat(np.eye(4)[None], t, axis=0)
    moving[:, 0, 3] = 0.01 * np.arange(t)  # 1 cm per frame
    held = held_object_masks(depth, rgb, contact, gripper, camera_poses=moving)
    for i in np.flatnonzero(contact):
        assert mask_iou(held[i] & ~gripper[i], box) > 0.95
    # the view barely changes (the table is as still as the box) but the camera moves: the view test finds
    # nothing, the camera's travel does
    still = np.repeat(rgb[3:4], t, axis=0)
    still_depth = np.repeat(depth[3:4], t, axis=0)
    assert not held_object_masks(still_depth, still, contact, gripper).any()
    assert held_object_masks(still_depth, still, contact, gripper, camera_poses=moving)[contact].any()
    # a camera at rest: nothing, although the table slides through the view
    rest = np.repeat(np.eye(4)[None], t, axis=0)
    assert not held_object_masks(depth, rgb, contact, gripper, camera_poses=rest).any()
    # rotation alone counts as travel (5 degrees per frame about z)
    ang = np.radians(5.0) * np.arange(t)
    turning = rest.copy()
    turning[:, 0, 0], turning[:, 0, 1], turning[:, 1, 0], turning[:, 1, 1] = (
        np.cos(ang),
        -np.sin(ang),
        np.sin(ang),
        np.cos(ang),
    )
    assert held_object_masks(depth, rgb, contact, gripper, camera_poses=turning)[contact].any()


def _carried_box_over_plain_table(t: int = 14):
    """A camera sliding 1 cm per frame over a plain table (uniform colour, fronto-parallel: every frame looks
    the same) while carrying a box under its gripper, rendered consistently with the poses."""
    h = w = 64
    k = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 32.0], [0.0, 0.0, 1.0]])
    poses = np.repeat(np.eye(4)[None], t, axis=0)
    poses[:, 0, 3] = 0.01 * np.arange(t)
    depth = np.full((t, h, w), 0.30, np.float32)
    rgb = np.full((t, h, w, 3), 100, np.uint8)
    gripper = np.zeros((t, h, w), bool)
    gripper[:, 56:] = True
    depth[:, 56:], rgb[:, 56:] = 0.05, 30
    box = np.zeros((h, w), bool)
    box[40:56, 22:42] = True
    contact = np.zeros(t, bool)
    contact[2:13] = True
    depth[:, box] = 0.15
    rgb[:, box] = 200
    return depth, rgb, gripper, box, contact, poses, k


def test_held_object_masks_static_world_test_rejects_a_plain_table() -> None:
    """A plain table slid over looks the same in every frame (stable in depth and colour, touching the
    gripper), so stability alone takes it for held; with the cameras' poses and intrinsics it is where a
    static world puts it, and only the carried box contradicts a static world."""
    from lerobot_dcoda.synthesis.masks import held_object_masks

    depth, rgb, gripper, box, contact, poses, k = _carried_box_over_plain_table()
    table = ~box & ~gripper[0]
    stable_only = held_object_masks(depth, rgb, contact, gripper, camera_poses=poses)
    assert stable_only[contact][:, table].mean() > 0.9  # the failure the static-world test exists for
    held = held_object_masks(depth, rgb, contact, gripper, camera_poses=poses, intrinsics=k)
    assert not held[~contact].any()
    for i in np.flatnonzero(contact):
        assert mask_iou(held[i] & ~gripper[i], box) > 0.95, i
    # the camera at rest: nothing tells the box from the table, nothing is held
    rest = np.repeat(np.eye(4)[None], len(poses), axis=0)
    assert not held_object_masks(depth, rgb, contact, gripper, camera_poses=rest, intrinsics=k).any()


def test_warp_of_a_view_that_is_all_gripper_keeps_it() -> None:
    """Every pixel masked (a held object filling the view): nothing to reproject, the source stays."""
    from lerobot_dcoda.synthesis.base import Intrinsics
    from lerobot_dcoda.synthesis.warp import warp_view

    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (16, 16, 3), dtype=np.uint8)
    depth = np.full((16, 16), 0.2, np.float32)
    t = np.eye(4)
    t[:3, 3] = [0.01, 0.0, 0.0]
    out = warp_view(
        img,
        depth,
        t,
        Intrinsics(fx=20.0, fy=20.0, cx=8.0, cy=8.0, width=16, height=16),
        gripper=np.ones((16, 16), bool),
    )
    np.testing.assert_array_equal(out[0], img)


def test_training_pairs_can_use_augments_masks_with_the_held_object_kept_fixed(lift_ball_dataset) -> None:
    """train-model --gripper-masks hybrid --held-object-masks: the pairs' masks are augment's (render on
    contactless frames; + fixed mount and held object on contact-rich ones), and on pairs whose source holds
    the ball that warp comes closer to the real target frame (the ball moved with the grippers) than the
    render-only warp, which treats the ball as scenery."""
    from lerobot_dcoda.models.data import load_frames, relative_poses, sample_pairs, warp_pairs
    from lerobot_dcoda.synthesis.metrics import psnr

    ds = [(lift_ball_dataset.repo_id, lift_ball_dataset.root)]
    render = load_frames(ds, holdout_episodes=1, gripper_masks="render")
    held = load_frames(ds, holdout_episodes=1, gripper_masks="hybrid", held_object_masks=True)
    extra = {a: (held.masks[a] & ~render.masks[a]).reshape(len(held), -1).sum(axis=1) for a in ("left", "right")}
    for a in ("left", "right"):
        assert (held.masks[a] | ~render.masks[a]).all(), "augment's masks include the rendered gripper"
    grown = np.flatnonzero((extra["left"] > 50) & (extra["right"] > 50))
    assert len(grown) >= 10, "the grasp-and-lift frames should get held pixels in both views"
    assert (extra["left"] == 0).sum() >= 10, "contactless frames keep the render alone"
    src, tgt = sample_pairs(held, 5, 15, 2, np.random.default_rng(0))
    keep = np.isin(src, grown)
    src, tgt = src[keep][:40], tgt[keep][:40]
    pose = relative_poses(held, src, tgt)
    plain, _ = warp_pairs(render, src, pose)
    kept, _ = warp_pairs(held, src, pose)
    gains = [
        psnr(kept[i, j], held.rgb[a][tgt[i]]) - psnr(plain[i, j], held.rgb[a][tgt[i]])
        for j, a in enumerate(("left", "right"))
        for i in range(len(src))
    ]
    assert len(gains) >= 20
    assert np.median(gains) > 1.0, np.round(gains, 2)  # measured 6.2 dB
