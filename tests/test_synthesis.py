"""Synthesizers (issue 4 item 4): the interface, ``identity``, ``warp`` geometry, ``oracle`` ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_dcoda.robots.poses import make_pose
from lerobot_dcoda.synthesis import (
    Intrinsics,
    MissingDepthError,
    OracleError,
    SimContext,
    SynthesisBatch,
    SynthesisInputError,
    SynthesizerConfig,
    WarpConfig,
    available_synthesizers,
    make_synthesizer,
    warp_view,
)
from lerobot_dcoda.synthesis.metrics import psnr, ssim

ARMS = ("left", "right")
K = Intrinsics(fx=100.0, fy=100.0, cx=64.0, cy=64.0, width=128, height=128)


def texture(seed: int, h: int = 128, w: int = 128) -> np.ndarray:
    """A smooth random colour texture (bilinear sampling of it at integer offsets is exact)."""
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def gripper_block(h: int = 128, w: int = 128) -> np.ndarray:
    m = np.zeros((h, w), bool)
    m[96:, 40:88] = True  # the fingers enter from the bottom edge
    return m


def plane_batch(n: int, t: np.ndarray, depth: float = 0.5, masks: bool = True) -> SynthesisBatch:
    imgs = {a: np.stack([texture(10 * i + k) for i in range(n)]) for k, a in enumerate(ARMS)}
    return SynthesisBatch(
        images=imgs,
        perturbations={a: np.broadcast_to(t, (n, 4, 4)).copy() for a in ARMS},
        intrinsics={a: K for a in ARMS},
        depth={a: np.full((n, 128, 128), depth, np.float32) for a in ARMS},
        gripper_masks={a: gripper_block() for a in ARMS} if masks else None,
    )


# ------------------------------------------------------------------------------------------- interface
def test_registry_lists_the_training_free_synthesizers_and_rejects_unknown_names() -> None:
    assert {"identity", "warp", "oracle"} <= set(available_synthesizers())
    assert {"identity", "warp", "oracle"} <= set(SynthesizerConfig.get_known_choices())
    assert make_synthesizer("warp", method="forward").config.method == "forward"
    assert make_synthesizer(WarpConfig(inpaint="ns")).config.type == "warp"
    with pytest.raises(ValueError, match="available"):
        make_synthesizer("nerf")


def test_identity_is_exact() -> None:
    b = plane_batch(3, make_pose(None, [0.01, 0.0, 0.0]))
    out = make_synthesizer("identity")(b)
    for a in ARMS:
        np.testing.assert_array_equal(out.images[a], b.images[a])
        assert out.images[a] is not b.images[a]


def test_metrics_on_identical_and_different_images() -> None:
    x = texture(0)
    assert psnr(x, x) == float("inf") and ssim(x, x) == pytest.approx(1.0)
    y = np.clip(x.astype(int) + 10, 0, 255).astype(np.uint8)
    assert 25 < psnr(x, y) < 30 and ssim(x, y) < 1.0


# ------------------------------------------------------------------------------------------------ warp
@pytest.mark.parametrize("method", ["backward", "forward"])
def test_warp_with_identity_perturbation_reproduces_the_source(method: str) -> None:
    rng = np.random.default_rng(0)
    b = plane_batch(2, np.eye(4))
    b.depth = {a: rng.uniform(0.2, 2.0, (2, 128, 128)).astype(np.float32) for a in ARMS}
    out = make_synthesizer("warp", method=method)(b)
    for a in ARMS:
        v = out.valid[a]
        np.testing.assert_array_equal(out.images[a][v], b.images[a][v])
        # only the one-pixel ring dropped around the gripper is filled in
        assert v.mean() > 0.97


@pytest.mark.parametrize("method", ["backward", "forward"])
@pytest.mark.parametrize(("depth", "shift_px"), [(0.5, 5), (0.25, 10)])
def test_warp_moves_a_textured_plane_by_the_right_offset(method: str, depth: float, shift_px: int) -> None:
    """Camera moved 2.5 cm along its +x: a fronto-parallel plane at Z slides left by fx * 0.025 / Z pixels."""
    b = plane_batch(1, make_pose(None, [0.025, 0.0, 0.0]), depth=depth)
    out = make_synthesizer("warp", method=method)(b)
    grip = gripper_block()
    for a in ARMS:
        src, dst = b.images[a][0], out.images[a][0]
        np.testing.assert_array_equal(dst[grip], src[grip])  # the gripper moves with the camera: fixed
        valid = out.valid[a][0][:, : 128 - shift_px] & ~grip[:, : 128 - shift_px]
        diff = np.abs(dst[:, : 128 - shift_px].astype(int) - src[:, shift_px:].astype(int))
        assert diff[valid].max() <= 1
        # everything but a pixel ring next to the gripper (dropped on purpose) is reprojected, not filled
        expected = ~grip[:, : 128 - shift_px] & ~grip[:, shift_px:]
        assert valid.sum() > 0.95 * expected.sum()
        # the target depth comes along (a plane moved parallel to itself keeps its depth)
        np.testing.assert_allclose(out.depth[a][0][out.valid[a][0]], depth, atol=1e-5)
        # the strip the source never saw is a hole, filled in (and flagged)
        assert not out.valid[a][0][:32, 128 - shift_px :].any()


def test_warp_forward_motion_magnifies_about_the_principal_point() -> None:
    """Moving 5 cm towards a plane at 0.5 m scales the image by 0.5 / 0.45 about (cx, cy)."""
    b = plane_batch(1, make_pose(None, [0.0, 0.0, 0.05]), masks=False)
    b.images = {a: np.zeros_like(b.images[a]) for a in ARMS}
    for a in ARMS:
        b.images[a][0, 63:65, 63 + 20 : 65 + 20] = 255  # a bright dot 20 px right of the centre
    out = make_synthesizer("warp", require_gripper_mask=False, inpaint="none")(b)
    cols = np.flatnonzero(out.images["left"][0, 63:65].max(axis=(0, 2)) > 127)
    centre = cols.mean() + 0.5 - 64.0
    assert centre == pytest.approx(20 * 0.5 / 0.45, abs=0.6)


def test_warp_on_rgb_only_input_raises_and_suggests_dcoda() -> None:
    b = plane_batch(1, np.eye(4))
    b.depth = None
    with pytest.raises(MissingDepthError, match="dcoda"):
        make_synthesizer("warp")(b)


def test_warp_without_a_gripper_mask_refuses_unless_allowed() -> None:
    b = plane_batch(1, make_pose(None, [0.01, 0.0, 0.0]), masks=False)
    with pytest.raises(SynthesisInputError, match="gripper"):
        make_synthesizer("warp")(b)
    make_synthesizer("warp", require_gripper_mask=False)(b)


def test_bad_shapes_are_named() -> None:
    b = plane_batch(2, np.eye(4))
    b.perturbations["left"] = np.eye(4)[None]
    with pytest.raises(SynthesisInputError, match="perturbations"):
        make_synthesizer("identity")(b)


@pytest.mark.parametrize("name", ["identity", "warp"])
def test_batch_permutation_permutes_the_outputs(name: str) -> None:
    """Every sample keeps its own perturbation (the reference implementation misaligns them)."""
    ts = [make_pose(None, [0.02, 0.0, 0.0]), make_pose(None, [0.0, -0.015, 0.0]), make_pose(None, [0.0, 0.0, 0.03])]
    b = plane_batch(3, np.eye(4))
    b.perturbations = {a: np.stack(ts if a == "left" else ts[::-1]) for a in ARMS}
    b.depth = {a: np.stack([np.full((128, 128), z, np.float32) for z in (0.3, 0.5, 0.8)]) for a in ARMS}
    perm = np.array([2, 0, 1])
    syn = make_synthesizer(name)
    full = syn(b)
    permuted = syn(b.take(perm))
    single = syn(b.take([1]))
    for a in ARMS:
        np.testing.assert_array_equal(permuted.images[a], full.images[a][perm])
        np.testing.assert_array_equal(single.images[a][0], full.images[a][1])


def test_warp_moves_a_labelled_part_by_its_own_motion() -> None:
    """A patch (part 1, 0.3 m away) moves 3 cm along +x while the camera stays: it slides 10 px right."""
    b = plane_batch(1, np.eye(4), depth=1.0)
    b.depth = {a: b.depth[a].copy() for a in ARMS}
    labels = np.zeros((1, 128, 128), np.int64)
    labels[0, 20:50, 20:50] = 1
    for a in ARMS:
        b.depth[a][0][labels[0] == 1] = 0.3
    motions = np.stack([np.eye(4), make_pose(None, [0.03, 0.0, 0.0])])[None]
    b.part_labels = {a: labels for a in ARMS}
    b.part_motions = {a: motions for a in ARMS}
    out = make_synthesizer("warp")(b)
    for a in ARMS:
        src, dst = b.images[a][0], out.images[a][0]
        np.testing.assert_array_equal(dst[21:49, 31:59], src[21:49, 21:49])
        assert out.valid[a][0][21:49, 31:59].all()
        assert not out.valid[a][0][25:45, 21:29].any()  # uncovered background behind the patch: a hole
        np.testing.assert_array_equal(dst[70:90, 70:120], src[70:90, 70:120])  # the static plane stays


def test_episode_gripper_masks_find_the_static_region() -> None:
    from lerobot_dcoda.synthesis.masks import episode_gripper_masks, mask_iou

    rng = np.random.default_rng(1)
    depth = {a: rng.uniform(0.3, 1.5, (24, 64, 64)).astype(np.float32) for a in ARMS}
    grip = np.zeros((64, 64), bool)
    grip[48:, 16:48] = True
    for a in ARMS:
        depth[a][:, grip] = 0.1
    masks = episode_gripper_masks(depth, {a: np.zeros(24) for a in ARMS})
    for a in ARMS:
        assert masks[a].shape == (24, 64, 64)
        assert mask_iou(masks[a][0], grip) > 0.95


def test_warp_view_is_deterministic() -> None:
    b = plane_batch(1, make_pose(None, [0.01, 0.004, 0.002]))
    one = warp_view(b.images["left"][0], b.depth["left"][0], b.perturbations["left"][0], K, gripper_block())
    two = warp_view(b.images["left"][0], b.depth["left"][0], b.perturbations["left"][0], K, gripper_block())
    np.testing.assert_array_equal(one[0], two[0])


# ---------------------------------------------------------------------------------------------- oracle
@pytest.fixture(scope="module")
def live_episode():
    """A few expert steps of coordinated_lift_ball, with float64 physics states and the observed frames."""
    import gym_dcoda

    env = gym_dcoda.make_env("coordinated_lift_ball", depth=True)
    obs, _ = env.reset(seed=4321)
    expert = env.task.make_expert(env)
    frames = []
    for _ in range(8):
        frames.append((env.sim_state(), np.concatenate([env.data.qpos[env.arm_qpos_adr[a]] for a in ARMS]), obs))
        obs, *_ = env.step(expert.act())
    yield env, frames
    env.close()


def _oracle_batch(env, frames, perts: dict[str, np.ndarray], joints: dict[str, np.ndarray] | None = None):
    from lerobot_dcoda.robots.profile import load_profile

    prof = load_profile("dcoda_bimanual_ur5e")
    states = np.stack([f[0] for f in frames])
    if joints is None:
        joints = {a: np.stack([f[1][6 * k : 6 * k + 6] for f in frames]) for k, a in enumerate(ARMS)}
    return SynthesisBatch(
        images={a: np.stack([f[2]["pixels"][f"{a}_wrist"] for f in frames]) for a in ARMS},
        perturbations=perts,
        intrinsics={a: prof.arm(a).wrist_camera.intrinsics for a in ARMS},
        sim=SimContext(env, states, joints),
    )


def test_oracle_at_identity_reproduces_the_observed_frame_exactly(live_episode) -> None:
    env, frames = live_episode
    eye = {a: np.tile(np.eye(4), (len(frames), 1, 1)) for a in ARMS}
    batch = _oracle_batch(env, frames, eye)
    out = make_synthesizer("oracle")(batch)
    for a in ARMS:
        np.testing.assert_array_equal(out.images[a], batch.images[a])
        np.testing.assert_allclose(out.depth[a], np.stack([f[2]["depth"][f"{a}_wrist"][..., 0] for f in frames]))


def test_oracle_camera_lands_on_c_t_and_wrong_joints_are_refused(live_episode) -> None:
    from lerobot_dcoda.perturb.config import PerturbConfig
    from lerobot_dcoda.perturb.relabel import relabel_episode
    from lerobot_dcoda.robots.kinematics import BimanualKinematics
    from lerobot_dcoda.robots.poses import pose_error
    from lerobot_dcoda.robots.profile import load_profile
    from lerobot_dcoda.synthesis import sim_context_from_relabel

    env, frames = live_episode
    prof = load_profile("dcoda_bimanual_ur5e")
    kin = BimanualKinematics(prof)
    state = np.stack([f[2]["agent_pos"] for f in frames]).astype(np.float64)
    rel = relabel_episode(kin, state, state.copy(), None, PerturbConfig(replace_every=2), 0)
    rows = np.flatnonzero(rel.augmented)
    assert len(rows) >= 3
    ctx = sim_context_from_relabel(env, rel, rows, np.stack([f[0] for f in frames]), prof)
    perts = {a: rel.camera_perturbation[a][rows] for a in ARMS}
    batch = _oracle_batch(env, [frames[i] for i in rows], perts)
    batch.sim = ctx
    out = make_synthesizer("oracle")(batch)
    for a in ARMS:
        assert out.info["camera_pos_err"][a] < 1e-4
        # the views really changed (and the check compares against C T, not C)
        assert psnr(out.images[a][0], batch.images[a][0]) < 40
    saved = env.sim_state()
    env.set_sim_state(ctx.sim_state[0])
    for a in ARMS:
        env.data.qpos[env.arm_qpos_adr[a]] = ctx.joints[a][0]
    import mujoco

    mujoco.mj_forward(env.model, env.data)
    for a in ARMS:
        want = ctx.source_camera_pose[a][0] @ perts[a][0]
        assert pose_error(env.camera_pose(f"{a}_wrist"), want)[0] < 1e-4
    env.set_sim_state(saved)
    # permuting the batch permutes the oracle renders too
    perm = np.roll(np.arange(len(rows)), 1)
    again = make_synthesizer("oracle")(batch.take(perm))
    for a in ARMS:
        np.testing.assert_array_equal(again.images[a], out.images[a][perm])
    # warp from the simulator's masks (and, optionally, its kinematic scene motion) beats copying the source
    batch.depth = {a: np.stack([frames[i][2]["depth"][f"{a}_wrist"][..., 0] for i in rows]) for a in ARMS}

    def score(name: str, **kw) -> float:
        res = make_synthesizer(name, **kw)(batch)
        return float(np.median([psnr(res.images[a][i], out.images[a][i]) for a in ARMS for i in range(len(rows))]))

    ident, plain, moving = score("identity"), score("warp"), score("warp", sim_scene_motion=True)
    assert plain > ident + 1.0 and moving > plain - 0.5
    # joints that do not realise T are refused
    bad = _oracle_batch(env, [frames[i] for i in rows], perts)
    with pytest.raises(OracleError, match="C T"):
        make_synthesizer("oracle")(bad)


def test_oracle_needs_a_simulator_context() -> None:
    with pytest.raises(SynthesisInputError, match="SimContext"):
        make_synthesizer("oracle")(plane_batch(1, np.eye(4)))


def test_oracle_reproduces_the_recorded_dataset_frame(lift_ball_dataset) -> None:
    """From the stored float32 ``sim.state`` the re-render matches the recorded frame up to video coding."""
    import gym_dcoda
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.robots.profile import load_profile

    src = open_source(lift_ball_dataset.repo_id, lift_ball_dataset.root)
    ep = src.read_episode(0)
    prof = load_profile("dcoda_bimanual_ur5e")
    rows = np.array([0, len(ep) // 2])
    env = gym_dcoda.make_env("coordinated_lift_ball", depth=True)
    try:
        states = ep.frames["sim.state"][rows].astype(np.float64)
        joints = {a: ep.state[rows][:, prof.arm(a).state_indices].astype(np.float64) for a in ARMS}
        batch = SynthesisBatch(
            images={"left": ep.left_rgb[rows], "right": ep.right_rgb[rows]},
            perturbations={a: np.tile(np.eye(4), (2, 1, 1)) for a in ARMS},
            intrinsics={a: prof.arm(a).wrist_camera.intrinsics for a in ARMS},
            sim=SimContext(env, states, joints),
        )
        out = make_synthesizer("oracle")(batch)
        for a in ARMS:
            for i in range(2):
                assert psnr(out.images[a][i], batch.images[a][i]) > 30  # H.264-coded source
            assert out.info["camera_pos_err"][a] < 1e-4
            recorded = ep.frames[f"sim.camera_pose.{a}_wrist"][rows].reshape(-1, 4, 4)
            for i in range(2):
                env.set_sim_state(states[i])
                np.testing.assert_allclose(env.camera_pose(f"{a}_wrist"), recorded[i], atol=1e-4)
        # the same stored state always renders the same pixels
        again = make_synthesizer("oracle")(batch)
        for a in ARMS:
            np.testing.assert_array_equal(again.images[a], out.images[a])
    finally:
        env.close()
