"""`lerobot-dcoda augment` end to end on a recorded simulator dataset (real decoding, IK, synthesis, writing)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_dcoda.cli.main import main
from lerobot_dcoda.configs import AugmentConfig
from lerobot_dcoda.robots.kinematics import BimanualKinematics
from lerobot_dcoda.robots.poses import pose_error
from lerobot_dcoda.robots.profile import profile_for_robot_type
from lerobot_dcoda.transform import DCodaTransform


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def augmented(lift_ball_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("aug") / "warp"
    before = _tree_hash(Path(lift_ball_dataset.root))
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id, root=lift_ball_dataset.root, output_root=str(out), synthesizer="warp"
    )
    result, stats = DCodaTransform(cfg).run()
    assert _tree_hash(Path(lift_ball_dataset.root)) == before, "the source dataset must never be modified"
    return cfg, result, stats


def test_output_holds_originals_and_twins_with_source_features(lift_ball_dataset, augmented):
    cfg, result, stats = augmented
    src = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    out = LeRobotDataset(result.repo_id, root=result.root, video_backend="pyav")
    assert out.meta.total_episodes == 2 * src.meta.total_episodes
    assert out.num_frames == 2 * src.num_frames
    assert out.fps == src.fps and out.meta.robot_type == src.meta.robot_type
    assert out.meta.features.keys() == src.meta.features.keys()
    assert out.meta.features["observation.state"]["names"] == src.meta.features["observation.state"]["names"]
    n0 = src.meta.episodes[0]["length"]
    selected = len(range(0, n0, cfg.k)) + len(range(0, src.meta.episodes[1]["length"], cfg.k))
    assert stats["augmented"] + stats["infeasible"] == selected
    assert stats["augmented"] >= 0.9 * selected


def test_every_kth_state_replaced_and_rigidly_consistent(lift_ball_dataset, augmented):
    """Replaced rows: new joints whose FK camera pose is the perturbed C·T recorded in provenance; others untouched."""
    cfg, result, _ = augmented
    src = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    out = LeRobotDataset(result.repo_id, root=result.root, video_backend="pyav")
    prov = json.loads((Path(result.root) / "meta" / "dcoda.json").read_text())
    twin = next(e for e in prov["episodes"] if e.get("source_episode") == 0 and e.get("augmented"))
    replaced = {r["frame_index"]: r for r in twin["replaced_frames"]}
    assert replaced and all(t % cfg.k == 0 for t in replaced)
    start = out.meta.episodes[twin["episode_index"]]["dataset_from_index"]
    kin = BimanualKinematics(profile_for_robot_type(src.meta.robot_type))
    for t in range(src.meta.episodes[0]["length"]):
        a, b = src[t], out[start + t]
        ds = np.abs(a["observation.state"].numpy() - b["observation.state"].numpy()).max()
        np.testing.assert_array_equal(a["action"].numpy(), b["action"].numpy())  # absolute targets kept
        if t not in replaced:
            assert ds == 0.0, t
            continue
        assert ds > 1e-4, t
        poses = kin.poses(b["observation.state"].numpy()[None].astype(np.float64), ("camera",))
        for arm in ("left", "right"):
            c_src = src[t][f"sim.camera_pose.{arm}_wrist"].numpy().reshape(4, 4).astype(np.float64)
            target = c_src @ np.asarray(replaced[t][arm]["T"])
            pos, rot = pose_error(poses[arm]["camera"][0], target)
            assert pos < 2e-3 and rot < 2e-2, (t, arm, pos, rot)
            move = np.linalg.norm(target[:3, 3] - c_src[:3, 3])
            assert 0.009 < move < 0.021, (t, arm, move)  # the 1-2 cm translation of the paper


def test_contact_rich_frames_share_one_world_translation(lift_ball_dataset, augmented):
    _, result, _ = augmented
    src = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    prov = json.loads((Path(result.root) / "meta" / "dcoda.json").read_text())
    checked = 0
    for ep in prov["episodes"]:
        if not ep.get("augmented"):
            continue
        start = src.meta.episodes[ep["source_episode"]]["dataset_from_index"]
        for r in ep["replaced_frames"]:
            if not r["contact"]:
                continue
            moves = []
            for arm in ("left", "right"):
                c = src[start + r["frame_index"]][f"sim.camera_pose.{arm}_wrist"].numpy().reshape(4, 4)
                moves.append((c.astype(np.float64) @ np.asarray(r[arm]["T"]))[:3, 3] - c[:3, 3])
            np.testing.assert_allclose(moves[0], moves[1], atol=1e-5)
            checked += 1
    assert checked > 0, "lift-ball episodes have contact-rich replaced frames"


def test_identity_keeps_images_and_output_exists_is_refused(lift_ball_dataset, tmp_path, capsys):
    out = tmp_path / "id"
    args = ["augment", "--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    args += ["--output-root", str(out), "--synthesizer", "identity", "--episodes", "[0]", "--augmented-only"]
    assert main(args) == 0
    assert "augmented" in capsys.readouterr().out
    ds = LeRobotDataset("x", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 1
    assert main(args) == 1
    assert "exists" in capsys.readouterr().err


def test_translation_bounds_set_how_far_the_cameras_move(lift_ball_dataset, tmp_path, capsys):
    args = ["augment", "--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    args += ["--synthesizer", "identity", "--augmented-only"]
    bad = [*args, "--output-root", str(tmp_path / "bad"), "--min-translation", "0.03", "--max-translation", "0.02"]
    assert main(bad) == 1
    assert "min_translation" in capsys.readouterr().err
    out = tmp_path / "small"
    assert main([*args, "--output-root", str(out), "--min-translation", "0.003", "--max-translation", "0.005"]) == 0
    prov = json.loads((out / "meta" / "dcoda.json").read_text())
    moves = [
        np.linalg.norm(np.asarray(r[arm]["T"])[:3, 3])
        for ep in prov["episodes"]
        for r in ep.get("replaced_frames", [])
        for arm in ("left", "right")
    ]
    contact = [r for ep in prov["episodes"] for r in ep.get("replaced_frames", []) if r["contact"]]
    assert len(moves) >= 10 and contact, "contact-rich frames find a shared move in a narrow range too"
    assert min(moves) > 0.0029 and max(moves) < 0.0051, (min(moves), max(moves))


def test_warp_needs_depth(tmp_path, capsys):
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.record import record

    root = tmp_path / "rgb"
    record(RecordConfig(num_episodes=1, repo_id="local/rgb", root=str(root), depth=False, sim_ground_truth=False))
    args = ["augment", "--repo-id", "local/rgb", "--root", str(root), "--output-root", str(tmp_path / "o")]
    rc = main([*args, "--synthesizer", "warp"])
    assert rc == 1
    assert "needs wrist depth" in capsys.readouterr().err


def test_python_api_takes_and_returns_lerobot_datasets(lift_ball_dataset, tmp_path):
    src = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    cfg = AugmentConfig(output_root=str(tmp_path / "api"), synthesizer="identity", episodes=[1], augmented_only=True)
    out = DCodaTransform(cfg)(src)
    assert isinstance(out, LeRobotDataset)
    assert out.meta.total_episodes == 1 and out.num_frames == src.meta.episodes[1]["length"]


def test_visualize_writes_pair_sheets_and_coverage(augmented, tmp_path):
    import cv2

    from lerobot_dcoda.visualize import visualize

    _, result, stats = augmented
    paths = visualize(result.repo_id, str(result.root), str(tmp_path / "vis"))
    names = sorted(p.name for p in paths)
    assert names == ["pairs_episode_0000.png", "pairs_episode_0001.png", "state_coverage.png"]
    sheet = cv2.imread(str(tmp_path / "vis" / "pairs_episode_0000.png"))
    assert sheet.shape[1] == 4 * 128 and sheet.shape[0] == 8 * 128  # 4 views per row, up to 8 replaced frames


def test_nan_and_out_of_limit_frames_are_kept_original_and_counted(lift_ball_dataset, tmp_path):
    """A corrupted copy of the source: frame 0 NaN, frame 6 beyond the elbow's ±π limit; both are due for
    replacement (k = 6) and must stay untouched while the rest of the episode is augmented."""
    import shutil

    import pyarrow.parquet as pq

    src = tmp_path / "bad_src"
    shutil.copytree(lift_ball_dataset.root, src)
    (path,) = sorted((src / "data").rglob("*.parquet"))
    table = pq.read_table(path).to_pandas()
    first = table.index[table["episode_index"] == 0][:7]
    table.at[first[0], "observation.state"] = np.full(14, np.nan, np.float32)
    bad = np.array(table.at[first[6], "observation.state"], np.float32)
    bad[2] = 4.0  # elbow range is ±π
    table.at[first[6], "observation.state"] = bad
    pq.write_table(__import__("pyarrow").Table.from_pandas(table, preserve_index=False), path)
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id, root=str(src), output_root=str(tmp_path / "out"),
        synthesizer="identity", episodes=[0], augmented_only=True,
    )  # fmt: skip
    result, stats = DCodaTransform(cfg).run()
    assert stats["skipped_invalid"] == 2
    prov = json.loads((Path(result.root) / "meta" / "dcoda.json").read_text())
    replaced = {r["frame_index"] for r in prov["episodes"][0]["replaced_frames"]}
    assert 0 not in replaced and 6 not in replaced and 12 in replaced


def test_held_object_masks_change_only_contact_rich_twins(lift_ball_dataset, augmented, tmp_path):
    """Held-object masks (the default) keep what both grippers hold fixed on contact-rich frames (the ball
    under the shared perturbation); contactless frames get the same perturbation and the same images as
    with ``--no-held-object-masks``."""
    cfg, result, _ = augmented
    assert cfg.held_object_masks
    out = tmp_path / "without_held"
    args = ["augment", "--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    args += ["--output-root", str(out), "--synthesizer", "warp", "--episodes", "[0]", "--augmented-only"]
    assert main([*args, "--no-held-object-masks"]) == 0
    held = LeRobotDataset("x", root=out, video_backend="pyav")  # without: compared with the default below
    base = LeRobotDataset("y", root=result.root, video_backend="pyav")
    prov = json.loads((Path(result.root) / "meta" / "dcoda.json").read_text())
    twin = next(e for e in prov["episodes"] if e.get("augmented") and e["source_episode"] == 0)
    start = base.meta.episodes[twin["episode_index"]]["dataset_from_index"]
    diff = {True: [], False: []}
    for r in twin["replaced_frames"]:
        a = held[r["frame_index"]]["observation.images.left_wrist"].numpy()
        b = base[start + r["frame_index"]]["observation.images.left_wrist"].numpy()
        diff[bool(r["contact"])].append(float(np.abs(a - b).mean()))
    assert diff[True] and diff[False]
    assert np.median(diff[True]) > 3 * max(np.median(diff[False]), 1e-3), diff


def test_scene_motion_moves_the_other_arm_in_the_twins(lift_ball_dataset, augmented, tmp_path):
    """``--scene-motion auto`` (the default) moves the other arm by its relabelled joints in each warped view;
    ``none`` warps a static scene: the twins differ, and only where an arm is in the other's view."""
    cfg, result, _ = augmented
    assert cfg.scene_motion == "auto"
    out = tmp_path / "static"
    args = ["augment", "--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    args += ["--output-root", str(out), "--synthesizer", "warp", "--episodes", "[0]", "--augmented-only"]
    assert main([*args, "--scene-motion", "none"]) == 0
    static = LeRobotDataset("x", root=out, video_backend="pyav")
    base = LeRobotDataset("y", root=result.root, video_backend="pyav")
    prov = json.loads((Path(result.root) / "meta" / "dcoda.json").read_text())
    twin = next(e for e in prov["episodes"] if e.get("augmented") and e["source_episode"] == 0)
    start = base.meta.episodes[twin["episode_index"]]["dataset_from_index"]
    changed = []
    for r in twin["replaced_frames"]:
        for key in ("observation.images.left_wrist", "observation.images.right_wrist"):
            a = static[r["frame_index"]][key].numpy()
            b = base[start + r["frame_index"]][key].numpy()
            changed.append(float((np.abs(a - b).max(axis=0) > 0.1).mean()))
    # some views show the other arm (moved: a visible share of the pixels changes), others do not (unchanged)
    assert max(changed) > 0.02 and min(changed) < 0.01, changed
    recorded = json.loads((Path(out) / "meta" / "dcoda.json").read_text())["config"]["augment"]
    assert recorded["scene_motion"] == "none"


def test_scene_motion_modes_are_checked(tmp_path, capsys):
    root = tmp_path / "rgb"
    from lerobot_dcoda.configs import RecordConfig
    from lerobot_dcoda.dataset.record import record

    record(RecordConfig(num_episodes=1, repo_id="local/rgb2", root=str(root), depth=False, sim_ground_truth=False))
    args = ["augment", "--repo-id", "local/rgb2", "--root", str(root), "--output-root", str(tmp_path / "o")]
    assert main([*args, "--scene-motion", "sideways"]) == 1
    assert "--scene-motion must be one of" in capsys.readouterr().err
    assert main([*args, "--scene-motion", "kinematic"]) == 1
    assert "no wrist depth" in capsys.readouterr().err


def test_twins_of_an_episode_replace_other_states_and_twin_0_is_the_single_run(lift_ball_dataset, augmented, tmp_path):
    """--num-twins 3: twin j replaces the states of phase j mod k with perturbations of its own (IK-consistent
    like any twin); twin 0 is exactly the twin a one-twin run makes, so more twins never change the first."""
    cfg1, single, _ = augmented
    out = tmp_path / "twins"
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id,
        root=lift_ball_dataset.root,
        output_root=str(out),
        synthesizer="warp",
        episodes=[0],
        augmented_only=True,
        num_twins=3,
    )
    result, stats = DCodaTransform(cfg).run()
    assert result.num_augmented_episodes == 3 and result.num_original_episodes == 0
    prov = json.loads((out / "meta" / "dcoda.json").read_text())
    assert prov["counts"]["twins_per_episode"] == 3 and prov["config"]["augment"]["num_twins"] == 3
    twins = prov["episodes"]
    layout = [(e["source_episode"], e["twin"], e["info"]["replace_phase"]) for e in twins]
    assert layout == [(0, 0, 0), (0, 1, 1), (0, 2, 2)]
    ref_prov = json.loads((Path(single.root) / "meta" / "dcoda.json").read_text())
    ref_twin = next(e for e in ref_prov["episodes"] if e["augmented"] and e["source_episode"] == 0)
    assert twins[0]["replaced_frames"] == ref_twin["replaced_frames"]

    src = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    ref = LeRobotDataset(single.repo_id, root=single.root, video_backend="pyav")
    ds = LeRobotDataset("x", root=out, video_backend="pyav")
    n = src.meta.episodes[0]["length"]

    def states(d, ep):
        a = d.meta.episodes[ep]["dataset_from_index"]
        return np.asarray(d.hf_dataset["observation.state"][a : a + n])

    np.testing.assert_array_equal(states(ds, 0), states(ref, ref_twin["episode_index"]))
    kin = BimanualKinematics(profile_for_robot_type(src.meta.robot_type))
    orig = states(src, 0)
    for e in twins[1:]:
        rows = [r["frame_index"] for r in e["replaced_frames"]]
        assert rows and all(t % cfg.k == e["twin"] for t in rows)
        st = states(ds, e["episode_index"])
        kept = np.setdiff1d(np.arange(n), rows)
        np.testing.assert_array_equal(st[kept], orig[kept])
        assert np.abs(st[rows] - orig[rows]).max(axis=1).min() > 1e-4  # every replaced state moved
        r = e["replaced_frames"][len(rows) // 2]
        t = r["frame_index"]
        poses = kin.poses(st[t][None].astype(np.float64), ("camera",))
        for arm in ("left", "right"):
            c_src = np.asarray(src[t][f"sim.camera_pose.{arm}_wrist"], np.float64).reshape(4, 4)
            pos, rot = pose_error(poses[arm]["camera"][0], c_src @ np.asarray(r[arm]["T"]))
            assert pos < 2e-3 and rot < 2e-2, (e["twin"], t, arm, pos, rot)
    assert stats["augmented"] == sum(len(e["replaced_frames"]) for e in twins)


def test_twin_seeds_keep_twin_0_and_differ_per_twin():
    from lerobot_dcoda.perturb.sampling import frame_rng
    from lerobot_dcoda.transform import synthesis_noise_seed

    assert synthesis_noise_seed(3, 7, 0) == 3 * 100003 + 7  # the single-twin rule, unchanged
    seeds = {synthesis_noise_seed(3, 7, j) for j in range(4)} | {synthesis_noise_seed(3, 8, j) for j in range(4)}
    assert len(seeds) == 8
    assert frame_rng(1, 2, 3).random() == np.random.default_rng([1, 2, 3]).random()
    assert frame_rng(1, 2, 3, twin=1).random() != frame_rng(1, 2, 3).random()


def test_more_twins_than_phases_warns_and_names_the_repeat(tmp_path, caplog):
    import logging

    from lerobot_dcoda.configs import AugmentConfig
    from lerobot_dcoda.transform import DCodaTransform

    with caplog.at_level(logging.WARNING, logger="lerobot_dcoda.transform"):
        DCodaTransform(AugmentConfig(output_root=str(tmp_path / "a"), k=2, num_twins=2))
    assert not caplog.records  # k twins: every state once, nothing repeats
    with caplog.at_level(logging.WARNING, logger="lerobot_dcoda.transform"):
        DCodaTransform(AugmentConfig(output_root=str(tmp_path / "b"), k=2, num_twins=3))
    assert len(caplog.records) == 1 and "--num-twins 3 > --k 2" in caplog.records[0].getMessage()
