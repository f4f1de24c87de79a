"""Contact decomposition (issue 3 item 4): each method on clear synthetic cases, the default against the
simulator's ground truth, and the errors for missing inputs."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_dcoda.contacts import (
    DEFAULT_METHOD,
    ContactInputError,
    ContactInputs,
    GripperMasks,
    MissingDependencyError,
    available_methods,
    detect_contacts,
    detect_dataset_contacts,
    estimate_masks,
    get_method,
    precision_recall_f1,
)
from lerobot_dcoda.contacts.depth import fill_mask, zscore_keep
from lerobot_dcoda.contacts.proprio import gripper_holding
from lerobot_dcoda.contacts.ssim import masked_ssim
from lerobot_dcoda.contacts.temporal import debounce, fill_gaps, hysteresis, runs

H = W = 64
FAR = 0.5  # background depth (m)


def finger_mask() -> np.ndarray:
    """Two open fingers entering from the bottom corners, like the simulator's wrist view."""
    m = np.zeros((H, W), bool)
    m[44:, 2:18] = True
    m[44:, 46:62] = True
    return m


def synthetic(contact: np.ndarray, kind: str = "between", seed: int = 0) -> ContactInputs:
    """An episode whose left arm touches an object on ``contact`` frames; the right arm never does.

    Gripper pixels are at 8-12 cm; the scene behind them changes every frame (the arm moves).
    ``kind="between"``: the object fills the space between the fingers, nearer than the fingertips;
    ``kind="side"``: the object continues a finger's depth across its silhouette.
    """
    rng = np.random.default_rng(seed)
    n = len(contact)
    m = finger_mask()
    grip_depth = np.where(m, np.linspace(0.08, 0.12, H)[:, None], 0).astype(np.float32)
    depth, rgb = {}, {}
    for arm in ("left", "right"):
        d = rng.uniform(0.3, FAR, (n, H, W)).astype(np.float32)
        d[:, m] = grip_depth[m]
        img = rng.integers(60, 200, (n, H, W, 3), dtype=np.uint8)
        img[:, m] = 30
        if arm == "left":
            for t in np.flatnonzero(contact):
                if kind == "between":
                    d[t, 48:, 20:44] = 0.09
                    img[t, 40:, 10:54] = 220
                else:
                    d[t, 44:, 18:24] = grip_depth[44:, 17:18]
                img[t, 44:, 2:18] = 220  # the object hides part of the finger
        depth[arm], rgb[arm] = d, img
    state = np.zeros((n, 14))
    return ContactInputs.from_arrays(state, state.copy(), rgb=rgb, depth=depth)


CONTACT = np.r_[np.zeros(12, bool), np.ones(8, bool), np.zeros(10, bool)]


def test_registry_lists_every_method_and_rejects_unknown_names():
    assert {"proprio", "depth", "depth_boundary", "comotion", "ssim", "hybrid", "sam2"} <= set(available_methods())
    assert DEFAULT_METHOD in available_methods()
    with pytest.raises(ValueError, match="Unknown contact method 'nope'"):
        get_method("nope")


def test_scores_and_temporal_helpers():
    assert precision_recall_f1(np.array([1, 1, 0, 0]), np.array([1, 0, 1, 0])) == (0.5, 0.5, 0.5)
    assert precision_recall_f1(np.zeros(3), np.zeros(3)) == (1.0, 1.0, 1.0)
    flick = np.array([0, 0, 1, 0, 0, 1, 1, 1, 0, 1, 1, 1], bool)
    assert debounce(flick, 2).tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1]
    assert hysteresis(np.array([0.0, 0.6, 0.4, 0.35, 0.1, 0.4]), on=0.5, off=0.3).tolist() == [0, 1, 1, 1, 0, 0]
    gappy = np.array([0, 1, 0, 0, 1, 0, 0, 0, 1, 0], bool)  # interior gaps of 2 and 3, edge gaps kept
    assert fill_gaps(gappy, 2).tolist() == [0, 1, 1, 1, 1, 0, 0, 0, 1, 0]
    assert fill_gaps(gappy, 3).tolist() == [0, 1, 1, 1, 1, 1, 1, 1, 1, 0]
    assert fill_gaps(gappy, 0).tolist() == gappy.tolist()
    # a long gap is bridged only after an established run (fills so far included), never after a flicker
    established = np.array([1, 1, 1, 1, 0, 1, 0, 0, 0, 1], bool)
    assert fill_gaps(established, 3, min_before=4).all()
    flicker = np.array([1, 0, 0, 0, 1, 1, 1, 1, 0], bool)
    assert fill_gaps(flicker, 3, min_before=4).tolist() == flicker.tolist()
    assert fill_gaps(flicker, 3).tolist() == [1, 1, 1, 1, 1, 1, 1, 1, 0]
    with pytest.raises(ValueError):
        hysteresis(np.zeros(3), on=0.1, off=0.2)
    assert zscore_keep(np.r_[np.full(50, 0.1), 5.0], 2.2).sum() == 50
    filled = fill_mask(finger_mask())
    assert filled[60, 30] and not finger_mask()[60, 30]


def test_proprio_gripper_closed_on_something():
    # commanded closed from frame 5: a free closure runs to 0.978, a grasp stalls at 0.70
    cmd = np.r_[np.zeros(5), np.ones(15)]
    free = np.r_[np.zeros(5), 0.6, 0.85, 0.95, np.full(12, 0.978)]
    grasp = np.r_[np.zeros(5), 0.6, np.full(14, 0.70)]
    kw = {"closed_command": 0.5, "hold_below": 0.97, "stall_tol": 0.02}
    assert not gripper_holding(free, cmd, **kw).any()
    held = gripper_holding(grasp, cmd, **kw)
    assert held[6:].all() and not held[:5].any()

    state = np.zeros((20, 14))
    state[:, 6], state[:, 13] = grasp, free
    action = np.zeros((20, 14))
    action[:, 6] = action[:, 13] = cmd
    res = detect_contacts(ContactInputs(state, action), "proprio")
    assert res.left[6:].all() and not res.right.any() and res.combined[6:].all()


def test_proprio_tracking_error_flags_a_blocked_arm():
    t = np.arange(200) / 10.0
    target = np.stack([0.6 * np.sin(0.7 * t * (1 + 0.3 * j) + j) for j in range(6)], axis=-1)
    state = np.zeros((200, 14))
    action = np.zeros((200, 14))
    for off in (0, 7):
        action[:, off : off + 6] = target
        state[1:, off : off + 6] = target[:-1]  # a servo one frame behind its target
    state[100:115, 0] = state[99, 0]  # the left shoulder is stopped by an obstacle for 15 frames
    res = detect_contacts(ContactInputs(state, action), "proprio")
    assert res.left[101:114].all() and not res.left[:99].any() and not res.left[117:].any()
    assert not res.right.any()


@pytest.mark.parametrize("method,kind", [("depth", "between"), ("depth_boundary", "side"), ("ssim", "between")])
def test_image_methods_on_clear_contact_and_no_contact(method, kind):
    ep = synthetic(CONTACT, kind)
    masks = GripperMasks.constant({"left": finger_mask(), "right": finger_mask()})
    res = detect_contacts(ep, method, masks=masks)
    assert res.per_arm.shape == (len(CONTACT), 2)
    assert precision_recall_f1(res.left, CONTACT)[2] == 1.0
    assert not res.right.any()


def test_comotion_sees_an_object_that_moves_with_the_gripper():
    ep = synthetic(CONTACT, "between")
    n = len(CONTACT)
    ep.state[:, :6] = np.arange(n)[:, None] * 0.01  # the left arm moves all along
    obj = ~finger_mask()
    obj[:30] = False
    for t in np.flatnonzero(CONTACT):
        ep.depth["left"][t][obj] = 0.15  # a pushed object, fixed in the view next to the fingers
    masks = GripperMasks.constant({"left": finger_mask(), "right": finger_mask()})
    res = detect_contacts(ep, "comotion", masks=masks, ring_px=8)
    assert res.left[CONTACT][1:].all() and not res.left[~CONTACT].any()
    assert not res.right.any()  # the right arm does not move: a static view there proves nothing


def test_hybrid_combines_holding_and_image_cues():
    ep = synthetic(CONTACT, "side")
    ep.state[:, 13] = 0.7  # the right gripper holds something the whole time
    ep.action[:, 13] = 1.0
    masks = GripperMasks.constant({"left": finger_mask(), "right": finger_mask()})
    res = detect_contacts(ep, "hybrid", depth_params={"masks": masks})
    assert (res.left == CONTACT).all() and res.right.all()
    assert (res.combined == (CONTACT | True)).all()


def test_masks_are_found_from_the_images_alone():
    ep = synthetic(CONTACT, "between")
    for source in ("depth", "rgb"):
        masks = estimate_masks([ep], source=source)
        for arm in ("left", "right"):
            m = masks.for_frames(arm, None, 1)[0]
            inter = (m & finger_mask()).sum()
            assert inter / finger_mask().sum() > 0.9 and inter / m.sum() > 0.9, (source, arm)


def test_depth_methods_need_depth_and_say_what_to_use_instead():
    ep = synthetic(CONTACT)
    rgb_only = ContactInputs(ep.state, ep.action, rgb=ep.rgb)
    for method in ("depth", "depth_boundary"):
        with pytest.raises(ContactInputError, match="needs wrist depth.*'ssim'"):
            detect_contacts(rgb_only, method)
    # the default still works without depth (proprioception only)
    assert detect_contacts(rgb_only).per_arm.shape == (len(CONTACT), 2)
    with pytest.raises(ContactInputError, match="needs the wrist RGB"):
        detect_contacts(ContactInputs(ep.state, ep.action), "ssim")


def test_sam2_without_package_or_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(MissingDependencyError, match="pip install sam2"):
        get_method("sam2")
    with pytest.raises(MissingDependencyError, match="checkpoint"):
        get_method("sam2", checkpoint=str(tmp_path / "missing.pt"))


def test_ssim_matches_identity_and_drops_on_change():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    m = finger_mask()
    assert masked_ssim(img, img, m) == pytest.approx(1.0)
    other = img.copy()
    other[m] = 255 - other[m]
    assert masked_ssim(img, other, m) < 0.5


@pytest.fixture(scope="module")
def lift_ball_source(lift_ball_dataset):
    from lerobot_dcoda.dataset.reader import open_source

    return open_source(lift_ball_dataset.repo_id, lift_ball_dataset.root)


def test_default_method_agrees_with_simulator_ground_truth(lift_ball_source):
    results = detect_dataset_contacts(lift_ball_source)
    import pandas as pd

    rows = pd.concat(pd.read_parquet(f) for f in sorted((lift_ball_source.root / "data").rglob("*.parquet")))
    ep_index = rows["episode_index"].to_numpy()
    contact = np.stack(rows["sim.contact"].to_numpy()) > 0.5
    pred, truth = [], []
    for idx, res in results.items():
        gt = contact[ep_index == idx]
        assert res.per_arm.shape == gt.shape and res.method == DEFAULT_METHOD
        pred.append(res.per_arm)
        truth.append(gt)
    gt = np.concatenate(truth)
    assert gt.any() and not gt.all()
    _, _, f1 = precision_recall_f1(np.concatenate(pred), gt)
    assert f1 >= 0.9
    _, _, f1_either = precision_recall_f1(np.concatenate(pred).any(1), gt.any(1))
    assert f1_either >= 0.9


def test_recorded_wrist_views_give_a_fixed_gripper_mask(lift_ball_source):
    ep = ContactInputs.from_episode(lift_ball_source.read_episode(0))
    masks = estimate_masks([ep])
    assert masks.source == "depth"
    for arm in ("left", "right"):
        m = masks.for_frames(arm, ep.gripper(arm), len(ep))[0]
        assert 0.02 < m.mean() < 0.4 and m[-1].any()  # the fingers enter from the bottom edge
    rgb_only = ContactInputs(ep.state, ep.action, ep.arms, rgb=ep.rgb)
    with pytest.raises(ContactInputError, match="needs wrist depth"):
        detect_contacts(rgb_only, "depth")


@pytest.fixture(scope="module", params=["coordinated_push_box", "push_block"])
def push_episode(request, tmp_path_factory):
    """One recorded push (seed 1: the co-motion cue drops out mid-push on both tasks; on push block it also
    fires on two single frames of the approach, 7 and 17 frames before the push), as contact inputs and the
    simulator's per-arm ground truth."""
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.dataset.record import record

    root = tmp_path_factory.mktemp("datasets") / request.param
    cfg = RecordConfig(
        task=request.param, num_episodes=1, seed=1, repo_id=f"local/test_{request.param}", root=str(root)
    )
    record(cfg)
    src = open_source(cfg.repo_id, root)
    ep = src.read_episode(0)
    return request.param, ContactInputs.from_episode(ep, fps=float(src.fps)), ep.frames["sim.contact"] > 0.5


def test_hybrid_fills_short_comotion_gaps_inside_a_push(push_episode):
    task, ep, gt = push_episode
    plain = get_method("hybrid", comotion_fill_gap=0, comotion_bridge_gap=0).fit([ep]).detect(ep)
    method = get_method("hybrid")
    hybrid = method.fit([ep]).detect(ep)
    limit, bridge = method.comotion_fill_gap, method.comotion_bridge_gap
    assert (limit, bridge, method.comotion_min_push) == (6, 16, 5)
    gaps = [
        (a, s, e) for a in range(2) for s, e, v in runs(plain.info["comotion"][:, a]) if not v and s > 0 and e < len(ep)
    ]
    short = [g for g in gaps if g[2] - g[1] <= limit]
    assert short and all(gt[s:e, a].all() for a, s, e in short)  # the cue drops out while the push goes on
    for a in range(2):
        co, filled = hybrid.info["comotion"][:, a], fill_gaps(plain.info["comotion"][:, a], limit)
        assert (co >= filled).all()  # every short gap filled ...
        assert (co <= fill_gaps(filled, bridge, method.comotion_min_push)).all()  # ... and nothing but bridges
    # Every dropout inside the push is filled, short or long. The recording (so its dropouts) differs between
    # hosts' CPUs: push box's cue dropped out for <= 6 frames on Intel hosts, for 1 and 11 on an AMD EPYC one.
    inside = [(a, s, e) for a, s, e in gaps if e - s <= bridge and gt[s:e, a].all()]
    assert all(hybrid.info["comotion"][s:e, a].all() for a, s, e in inside)
    added = hybrid.per_arm & ~plain.per_arm
    assert added.any() and gt[added].all()
    f1_plain, f1 = precision_recall_f1(plain.per_arm, gt)[2], precision_recall_f1(hybrid.per_arm, gt)[2]
    assert f1 > f1_plain
    if task == "push_block":  # the 7 and 17 frames between the approach's stray detections and the push
        long = [g for g in gaps if g[2] - g[1] > limit]
        assert long and all(not gt[s:e, a].any() and not hybrid.info["comotion"][s:e, a].any() for a, s, e in long)
