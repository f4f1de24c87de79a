"""Dataset I/O for `lerobot-dcoda augment`: layout detection, episode reader, safe resumable writer.

Every dataset here is written by the tests themselves with LeRobot's own ``LeRobotDataset.create``
(plus one recorded by the simulator), in each naming convention found in the wild: ours, ALOHA
(``cam_left_wrist`` + ``{"motors": [...]}``), LeRobot's bi_so (``left_*.pos``, stored as images) and
unnamed 14-dim vectors. The augmentation used is a real but trivial one: the episode copied with every
6th state replaced by a fixed vector, images untouched (the ``identity`` synthesizer).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.feature_utils import features_equal_for_merge
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from gym_dcoda import rig
from lerobot_dcoda.dataset.conventions import (
    LayoutOverrides,
    NoWristCamerasError,
    OneArmDatasetError,
    ShapeMismatchError,
    detect_layout,
)
from lerobot_dcoda.dataset.reader import (
    CorruptDataError,
    CorruptVideoError,
    DatasetNotFoundError,
    EpisodeData,
    MissingVideoError,
    has_episode_index,
    open_source,
)
from lerobot_dcoda.dataset.sim_features import sim_features
from lerobot_dcoda.dataset.writer import (
    AugmentedEpisode,
    OutputExistsError,
    ResumeMismatchError,
    read_provenance,
    staging_dir,
    write_augmented,
)

IMG = ["height", "width", "channels"]
ALOHA_MOTORS = [
    f"{side}_{j}"
    for side in ("left", "right")
    for j in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
]
BISO_MOTORS = [
    f"{side}_{j}.pos"
    for side in ("left", "right")
    for j in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
]
REPLACEMENT_STEP = 6


# ---------------------------------------------------------------------------------------------
# Dataset builders (LeRobot's own writer, no mocks)
# ---------------------------------------------------------------------------------------------
def _vector(names, dim=None):
    n = dim if dim is not None else len(names["motors"] if isinstance(names, dict) else names)
    return {"dtype": "float32", "shape": (n,), "names": names}


def sim_naming_features(size: int = 32, video: bool = True) -> dict:
    """Exactly the layout `lerobot-dcoda record` writes (via its own feature builder), at a tiny size."""
    return sim_features(list(rig.STATE_NAMES), size, size, depth=True, video=video, sim_state_dim=None)


def aloha_features(size: int = 32) -> dict:
    cams = ("cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist")
    feats = {f"observation.images.{c}": {"dtype": "video", "shape": (size, size, 3), "names": IMG} for c in cams}
    feats["observation.state"] = _vector({"motors": ALOHA_MOTORS})
    feats["observation.effort"] = _vector({"motors": ALOHA_MOTORS})
    feats["action"] = _vector({"motors": ALOHA_MOTORS})
    return feats


def biso_features(size: int = 32) -> dict:
    cams = ("top", "wrist_left", "wrist_right")
    feats = {f"observation.images.{c}": {"dtype": "image", "shape": (size, size, 3), "names": IMG} for c in cams}
    feats["observation.state"] = _vector(BISO_MOTORS)
    feats["action"] = _vector(BISO_MOTORS)
    return feats


def make_dataset(
    root: Path,
    repo_id: str,
    features: dict,
    *,
    episodes: int = 2,
    frames: int = 10,
    robot_type: str = "test_bimanual",
    nan_frames: dict[int, list[int]] | None = None,
) -> Path:
    """Write a small dataset with smooth, episode-dependent content (so mix-ups between episodes show)."""
    use_videos = any(ft["dtype"] == "video" for ft in features.values())
    ds = LeRobotDataset.create(
        repo_id, fps=10, features=features, root=root, robot_type=robot_type, use_videos=use_videos
    )
    for ep in range(episodes):
        for t in range(frames):
            frame: dict = {"task": f"task {ep % 2}"}
            for key, ft in features.items():
                shape = tuple(ft["shape"])
                if ft["dtype"] in ("image", "video"):
                    if (ft.get("info") or {}).get("is_depth_map"):
                        frame[key] = np.full(shape, 0.3 + 0.05 * t + 0.5 * ep, np.float32)
                    else:
                        h, w, _ = shape
                        yy, xx = np.mgrid[0:h, 0:w]
                        img = np.stack([(xx * 8 + t * 10) % 256, (yy * 8 + ep * 60) % 256, np.full_like(xx, 128)], -1)
                        frame[key] = img.astype(np.uint8)
                else:
                    vec = np.sin(np.arange(shape[0]) + 0.1 * t + ep).astype(np.float32)
                    if nan_frames and t in nan_frames.get(ep, []) and key == "observation.state":
                        vec[2] = np.nan
                    frame[key] = vec
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return root


def tree_hash(root: Path) -> str:
    """Content + layout hash of a directory, to prove a source dataset is never modified."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        h.update(str(path.relative_to(root)).encode())
        if path.is_file():
            h.update(path.read_bytes())
    return h.hexdigest()


def every_sixth_state(episode: EpisodeData, twin_index: int = 0) -> AugmentedEpisode:
    """The test augmentation: copy the episode, replace every 6th (finite) state by 0..D-1 (+ the twin index),
    starting at frame ``twin_index`` (as augment's twins shift their phase), images untouched."""
    twin = AugmentedEpisode.copy_of(episode, info={"synthesizer": "identity", "seed": episode.episode_index})
    dim = twin.frames[episode.layout.state_key].shape[1]
    for t in range(twin_index % REPLACEMENT_STEP, len(episode), REPLACEMENT_STEP):
        if t in episode.nonfinite_frames:
            continue
        twin.frames[episode.layout.state_key][t] = np.arange(dim, dtype=np.float32) + twin_index
        twin.replaced_frames.append(
            {
                "frame_index": t,
                "left": {"translation": np.array([0.01, 0.0, 0.0]), "rotation": [0.0, 0.0, 0.0]},
                "right": {"translation": np.array([0.0, 0.01, 0.0]), "rotation": [0.0, 0.0, 0.0]},
                "contact": bool(t % 12 == 0),
                "ik_error": np.float32(1e-4 * (t + 1)),
            }
        )
    return twin


@pytest.fixture(scope="module")
def sim_ds(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("sim") / "ds", "local/sim_small", sim_naming_features(), episodes=2)


CFG = {"synthesizer": "identity", "k": REPLACEMENT_STEP, "seed": 0}
MODEL = {"id": "identity", "sha256": "0" * 64}


@pytest.fixture(scope="module")
def sim_written(sim_ds, tmp_path_factory) -> tuple[Path, str, str]:
    """One uninterrupted run over ``sim_ds`` (shared: content checks and the resume reference), with source hashes."""
    before = tree_hash(sim_ds)
    src = open_source("local/sim_small", sim_ds)
    out = tmp_path_factory.mktemp("sim_out") / "out"
    write_augmented(src, out, "local/sim_aug", every_sixth_state, config=CFG, model=MODEL, progress=False)
    return out, before, tree_hash(sim_ds)


@pytest.fixture(scope="module")
def aloha_ds(tmp_path_factory) -> Path:
    return make_dataset(
        tmp_path_factory.mktemp("aloha") / "ds", "local/aloha_small", aloha_features(), robot_type="aloha"
    )


@pytest.fixture(scope="module")
def biso_ds(tmp_path_factory) -> Path:
    return make_dataset(
        tmp_path_factory.mktemp("biso") / "ds",
        "local/biso_small",
        biso_features(),
        robot_type="bi_so_follower",
        nan_frames={1: [3, 7]},
    )


# ---------------------------------------------------------------------------------------------
# Layout detection
# ---------------------------------------------------------------------------------------------
def test_detects_simulator_layout_on_a_recorded_dataset(lift_ball_dataset):
    src = open_source(lift_ball_dataset.repo_id, lift_ball_dataset.root)
    lay = src.layout
    assert (lay.left_wrist_key, lay.right_wrist_key) == (
        "observation.images.left_wrist",
        "observation.images.right_wrist",
    )
    assert lay.left_depth_key == "observation.images.left_wrist_depth" and lay.has_depth
    assert lay.other_camera_keys == ("observation.images.front",)
    assert lay.state_left.joint_indices == (0, 1, 2, 3, 4, 5) and lay.state_left.gripper_index == 6
    assert lay.state_right.indices == tuple(range(7, 14)) and lay.state_right.gripper_index == 13
    assert lay.action_left == lay.state_left and lay.joint_source == "names"


def test_reader_matches_lerobot_indexing(lift_ball_dataset):
    """Frames decoded per episode equal what LeRobotDataset returns frame by frame (same decoder)."""
    src = open_source(lift_ball_dataset.repo_id, lift_ball_dataset.root)
    ep = src.read_episode(1)
    ds = LeRobotDataset(lift_ball_dataset.repo_id, root=lift_ball_dataset.root, video_backend="pyav")
    start = ds.meta.episodes[1]["dataset_from_index"]
    for t in (17, len(ep) - 1):
        item = ds[start + t]
        rgb = (item["observation.images.right_wrist"].numpy().transpose(1, 2, 0) * 255).round()
        np.testing.assert_array_equal(rgb, ep.right_rgb[t])
        depth_mm = item["observation.images.left_wrist_depth"].numpy()[0]
        np.testing.assert_allclose(ep.left_depth[t] * 1000, depth_mm, atol=1.0)  # same codes, m vs mm arithmetic
        np.testing.assert_array_equal(item["observation.state"].numpy(), ep.state[t])
        np.testing.assert_array_equal(item["action"].numpy(), ep.action[t])
        np.testing.assert_array_equal(item["sim.contact"].numpy(), ep.frames["sim.contact"][t])
    assert ep.left_rgb.dtype == np.uint8 and ep.left_rgb.shape[1:] == (128, 128, 3)
    assert ep.left_depth.dtype == np.float32 and 0.01 < ep.left_depth.min() < ep.left_depth.max() < 10
    assert ep.task == "Lift the ball with both arms." and len(ep.tasks) == len(ep)
    np.testing.assert_allclose(np.diff(ep.timestamps), 0.1, atol=1e-5)
    assert ep.nonfinite_frames == ()


def test_detects_aloha_layout(aloha_ds):
    src = open_source("local/aloha_small", aloha_ds)
    lay = src.layout
    assert lay.left_wrist_key == "observation.images.cam_left_wrist"
    assert lay.right_wrist_key == "observation.images.cam_right_wrist"
    assert set(lay.other_camera_keys) == {"observation.images.cam_high", "observation.images.cam_low"}
    assert lay.left_depth_key is None and not lay.has_depth
    assert lay.joint_source == "motors" and lay.camera_source == "aloha"
    assert lay.state_left.joint_indices == (0, 1, 2, 3, 4, 5) and lay.state_left.gripper_index == 6
    assert lay.state_right.gripper_index == 13 and lay.state_right.names[0] == "right_waist"
    ep = src.read_episode(1)
    assert ep.left_rgb.shape == (10, 32, 32, 3) and ep.left_depth is None
    assert ep.frames["observation.effort"].shape == (10, 14), "non-bimanual extras come back untouched"
    assert ep.tasks[0] == "task 1"


def test_detects_biso_layout_stored_as_images(biso_ds):
    src = open_source("local/biso_small", biso_ds)
    lay = src.layout
    assert (lay.left_wrist_key, lay.right_wrist_key) == (
        "observation.images.wrist_left",
        "observation.images.wrist_right",
    )
    assert lay.state_left.names[0] == "left_shoulder_pan.pos" and lay.state_left.gripper_index == 5
    assert lay.state_right.joint_indices == (6, 7, 8, 9, 10) and lay.state_right.gripper_index == 11
    ep = src.read_episode(0)
    assert ep.left_rgb.dtype == np.uint8 and ep.left_rgb.shape == (10, 32, 32, 3)
    # PNG storage is lossless: the decoded frame is exactly what make_dataset wrote.
    yy, xx = np.mgrid[0:32, 0:32]
    np.testing.assert_array_equal(ep.left_rgb[4, ..., 0], (xx * 8 + 40) % 256)


@pytest.mark.parametrize(
    ("cams", "expect"),
    [
        (("left_wrist_cam", "right_wrist_cam", "overhead"), ("left_wrist_cam", "right_wrist_cam")),
        (("wrist_left", "wrist_right"), ("wrist_left", "wrist_right")),
        (("LeftWrist", "RightWrist"), ("LeftWrist", "RightWrist")),
        (("cam_left_wrist", "cam_right_wrist", "cam_high"), ("cam_left_wrist", "cam_right_wrist")),
        (("left_hand", "right_hand"), ("left_hand", "right_hand")),
    ],
)
def test_camera_spellings(cams, expect):
    feats = {f"observation.images.{c}": {"dtype": "video", "shape": (8, 8, 3), "names": IMG} for c in cams}
    feats["observation.state"] = feats["action"] = _vector(None, 14)
    lay = detect_layout(feats)
    assert (lay.left_wrist_key, lay.right_wrist_key) == tuple(f"observation.images.{c}" for c in expect)
    assert lay.joint_source == "position" and lay.state_left.indices == tuple(range(7))


def test_unnamed_state_is_split_by_position_and_overrides_win():
    feats = {
        "observation.images.a": {"dtype": "video", "shape": (8, 8, 3), "names": IMG},
        "observation.images.b": {"dtype": "video", "shape": (8, 8, 3), "names": IMG},
        "observation.state": _vector(None, 14),
        "action": _vector(None, 14),
    }
    with pytest.raises(NoWristCamerasError, match="left_wrist_key"):
        detect_layout(feats)
    ov = LayoutOverrides(
        left_wrist_key="observation.images.b",
        right_wrist_key="observation.images.a",
        left_state_indices=[7, 8, 9, 10, 11, 12, 13],
        right_state_indices=list(range(7)),
        left_gripper_index=7,
    )
    lay = detect_layout(feats, ov)
    assert lay.left_wrist_key == "observation.images.b" and lay.camera_source == "override"
    assert lay.state_left.gripper_index == 7 and lay.state_left.joint_indices == (8, 9, 10, 11, 12, 13)
    assert lay.state_right.gripper_index == 6, "gripper defaults to the last index of each arm"
    assert lay.action_left == lay.state_left, "action indices default to the state's"


# ---------------------------------------------------------------------------------------------
# Bad inputs
# ---------------------------------------------------------------------------------------------
def _feats(cams, state, action=None):
    feats = {f"observation.images.{c}": {"dtype": "video", "shape": (8, 8, 3), "names": IMG} for c in cams}
    feats["observation.state"] = state
    feats["action"] = action or state
    return feats


def test_no_wrist_cameras_lists_cameras_and_flags():
    with pytest.raises(NoWristCamerasError) as err:
        detect_layout(_feats(["cam_high", "cam_low"], _vector({"motors": ALOHA_MOTORS})))
    msg = str(err.value)
    assert "No wrist cameras" in msg and "observation.images.cam_high" in msg and "observation.images.cam_low" in msg
    assert "--left_wrist_key" in msg and "--right_wrist_key" in msg


def test_only_one_wrist_camera():
    with pytest.raises(NoWristCamerasError, match=r"Only one wrist camera \(observation.images.cam_left_wrist\)"):
        detect_layout(_feats(["cam_high", "cam_left_wrist"], _vector({"motors": ALOHA_MOTORS})))


def test_one_arm_dataset_names_dim_and_names():
    so100 = [f"{j}.pos" for j in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")]
    with pytest.raises(OneArmDatasetError) as err:
        detect_layout(_feats(["left_wrist", "right_wrist"], _vector(so100)))
    assert "dimension 6" in str(err.value) and "shoulder_pan.pos" in str(err.value)
    with pytest.raises(OneArmDatasetError, match="all on the left side"):
        detect_layout(_feats(["left_wrist", "right_wrist"], _vector(BISO_MOTORS[:6])))
    with pytest.raises(OneArmDatasetError, match="dimension 7"):
        detect_layout(_feats(["left_wrist", "right_wrist"], _vector(None, 7)))


def test_mismatched_state_and_action_shapes():
    with pytest.raises(ShapeMismatchError, match=r"\(14,\).*\(16,\)"):
        detect_layout(_feats(["left_wrist", "right_wrist"], _vector(None, 14), _vector(None, 16)))
    ok = detect_layout(
        _feats(["left_wrist", "right_wrist"], _vector(None, 14), _vector(None, 16)),
        LayoutOverrides(left_action_indices=list(range(7)), right_action_indices=list(range(8, 15))),
    )
    assert ok.action_right.indices == tuple(range(8, 15))


def test_one_arm_error_is_raised_when_opening(tmp_path):
    feats = {
        "observation.images.cam_left_wrist": {"dtype": "image", "shape": (8, 8, 3), "names": IMG},
        "observation.images.cam_right_wrist": {"dtype": "image", "shape": (8, 8, 3), "names": IMG},
        "observation.state": _vector(BISO_MOTORS[:6]),
        "action": _vector(BISO_MOTORS[:6]),
    }
    root = make_dataset(tmp_path / "one_arm", "local/one_arm", feats, episodes=1, frames=3)
    with pytest.raises(OneArmDatasetError, match="single arm"):
        open_source("local/one_arm", root)


def test_dataset_missing_offline_says_where_and_creates_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    missing = tmp_path / "nowhere" / "ds"
    with pytest.raises(DatasetNotFoundError) as err:
        open_source("someone/not_here", missing)
    assert str(missing) in str(err.value) and "HF_HUB_OFFLINE" in str(err.value)
    assert not missing.exists() and not missing.parent.exists(), "looking must not create directories"


def test_dataset_without_episode_index_is_called_incomplete_not_fetched(sim_ds, tmp_path, monkeypatch):
    # what a recording killed before its first episodes were finalized leaves behind
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    root = tmp_path / "copy"
    shutil.copytree(sim_ds, root)
    assert has_episode_index(root)
    shutil.rmtree(root / "meta" / "episodes")
    assert not has_episode_index(root)
    with pytest.raises(CorruptDataError, match="incomplete.*episode index.*--overwrite"):
        open_source("local/sim_small", root)


def test_missing_video_file_is_named(sim_ds, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(sim_ds, root)
    victim = root / "videos" / "observation.images.right_wrist" / "chunk-000" / "file-000.mp4"
    victim.unlink()
    with pytest.raises(MissingVideoError, match=str(victim)):
        open_source("local/sim_small", root)


def test_corrupt_video_file_is_named(sim_ds, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(sim_ds, root)
    victim = root / "videos" / "observation.images.left_wrist" / "chunk-000" / "file-000.mp4"
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 3])
    src = open_source("local/sim_small", root)
    with pytest.raises(CorruptVideoError, match=str(victim)):
        for ep in src:  # some episode's frames lie in the cut-off part
            assert ep is not None
    victim.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(CorruptVideoError, match=str(victim)):
        src.read_episode(0)


def test_nonfinite_state_frames_are_reported_not_fatal(biso_ds, tmp_path):
    src = open_source("local/biso_small", biso_ds)
    assert src.read_episode(0).nonfinite_frames == ()
    ep = src.read_episode(1)
    assert ep.nonfinite_frames == (3, 7)
    assert np.isnan(ep.state[3, 2]) and np.isfinite(ep.state[4]).all()


# ---------------------------------------------------------------------------------------------
# Writer: content, provenance, merge compatibility, safety
# ---------------------------------------------------------------------------------------------
def test_writes_originals_and_twins_merge_compatible(sim_ds, sim_written, tmp_path):
    out, hash_before, hash_after = sim_written
    assert hash_after == hash_before, "the source dataset must never be modified"
    assert not staging_dir(out).exists()
    src = open_source("local/sim_small", sim_ds)
    cfg, model = CFG, MODEL

    out_ds = LeRobotDataset("local/sim_aug", root=out, video_backend="pyav")
    src_ds = LeRobotDataset("local/sim_small", root=sim_ds, video_backend="pyav")
    assert out_ds.meta.total_episodes == 4 and out_ds.meta.total_frames == 40
    assert out_ds.fps == src_ds.fps and out_ds.meta.robot_type == src_ds.meta.robot_type
    assert features_equal_for_merge(src_ds.meta.features, out_ds.meta.features)
    for key, ft in src_ds.meta.features.items():
        strip = {k: v for k, v in ft.items() if k != "info"}
        assert {k: v for k, v in out_ds.meta.features[key].items() if k != "info"} == strip, key
        if ft.get("info", {}).get("is_depth_map"):
            assert out_ds.meta.features[key]["info"]["depth_unit"] == ft["info"]["depth_unit"]
    assert set(out_ds.meta.stats) >= {"observation.state", "action", "observation.images.left_wrist"}

    # Original episodes are byte-identical copies; twins differ only where the state was replaced.
    reader = open_source("local/sim_aug", out)
    for i in range(2):
        orig, copy, twin = src.read_episode(i), reader.read_episode(i), reader.read_episode(2 + i)
        for key in orig.frames:
            np.testing.assert_array_equal(copy.frames[key], orig.frames[key])
        replaced = np.arange(len(orig)) % REPLACEMENT_STEP == 0
        np.testing.assert_array_equal(twin.state[replaced], np.tile(np.arange(14, dtype=np.float32), (2, 1)))
        np.testing.assert_array_equal(twin.state[~replaced], orig.state[~replaced])
        np.testing.assert_array_equal(twin.action, orig.action)
        np.testing.assert_allclose(twin.left_depth, orig.left_depth, atol=2e-3)  # lossless codec, re-quantised
        assert np.abs(twin.left_rgb.astype(float) - orig.left_rgb).mean() < 4  # lossy re-encode of the twin
        assert twin.tasks == orig.tasks

    prov = read_provenance(out)
    assert prov["config"] == cfg and prov["model"] == model
    assert prov["source"]["repo_id"] == "local/sim_small" and prov["source"]["root"] == str(sim_ds.resolve())
    assert prov["source"]["revision"] and prov["counts"]["replaced_frames"] == 2 * 2
    twins = [e for e in prov["episodes"] if e["augmented"]]
    assert [(e["episode_index"], e["source_episode"]) for e in twins] == [(2, 0), (3, 1)]
    rec = twins[0]["replaced_frames"][1]
    assert rec["frame_index"] == 6 and rec["left"]["translation"] == [0.01, 0.0, 0.0]
    assert rec["contact"] is False and rec["ik_error"] == pytest.approx(7e-4)

    merged = tmp_path / "merged"
    from lerobot.datasets.dataset_tools import merge_datasets

    m = merge_datasets([src_ds, out_ds], output_repo_id="local/merged", output_dir=merged)
    assert m.meta.total_episodes == 6 and len(m) == 60
    assert m[len(m) - 1]["observation.images.left_wrist"].shape == (3, 32, 32)


def test_image_storage_roundtrip_and_augmented_only(biso_ds, tmp_path):
    src = open_source("local/biso_small", biso_ds)
    out = tmp_path / "out"
    write_augmented(src, out, "local/biso_aug", every_sixth_state, augmented_only=True, progress=False)
    ds = LeRobotDataset("local/biso_aug", root=out)
    assert ds.meta.total_episodes == 2 and ds.meta.video_keys == [] and len(ds.meta.image_keys) == 3
    prov = read_provenance(out)
    assert prov["augmented_only"] and all(e["augmented"] for e in prov["episodes"])
    # NaN frames were not replaced (the callback skipped them) and came through unchanged.
    assert [r["frame_index"] for r in prov["episodes"][1]["replaced_frames"]] == [0, 6]
    twin = open_source("local/biso_aug", out).read_episode(1)
    orig = src.read_episode(1)
    np.testing.assert_array_equal(twin.left_rgb, orig.left_rgb)  # PNG: lossless
    assert twin.nonfinite_frames == (3, 7)


def test_depth_stored_as_images_reads_back_in_metres(tmp_path):
    """Our simulator layout with ``--video false``: depth maps are LeRobot TIFF images, read back exactly."""
    root = make_dataset(tmp_path / "ds", "local/sim_png", sim_naming_features(16, video=False), episodes=1, frames=4)
    src = open_source("local/sim_png", root)
    assert src.layout.has_depth and src.meta.video_keys == []
    ep = src.read_episode(0)
    np.testing.assert_allclose(ep.left_depth[:, 0, 0], 0.3 + 0.05 * np.arange(4), rtol=1e-6)
    out = tmp_path / "out"
    write_augmented(src, out, "local/sim_png_aug", every_sixth_state, augmented_only=True, progress=False)
    twin = open_source("local/sim_png_aug", out).read_episode(0)
    np.testing.assert_array_equal(twin.right_depth, ep.right_depth)
    np.testing.assert_array_equal(twin.frames["observation.images.front"], ep.frames["observation.images.front"])


def test_skipped_episodes_and_malformed_twins(biso_ds, tmp_path):
    src = open_source("local/biso_small", biso_ds)

    def only_first(ep: EpisodeData, twin: int) -> AugmentedEpisode | None:
        return every_sixth_state(ep) if ep.episode_index == 0 else None

    res = write_augmented(src, tmp_path / "out", "local/biso_skip", only_first, progress=False)
    assert (res.num_original_episodes, res.num_augmented_episodes, res.skipped_source_episodes) == (2, 1, [1])
    assert read_provenance(tmp_path / "out")["skipped_source_episodes"] == [1]

    def broken(ep: EpisodeData, twin: int) -> AugmentedEpisode:
        twin = every_sixth_state(ep)
        del twin.frames["observation.images.top"]
        return twin

    with pytest.raises(ValueError, match=r"missing \['observation.images.top'\]"):
        write_augmented(src, tmp_path / "bad", "local/biso_bad", broken, progress=False)
    assert not (tmp_path / "bad").exists()


class _Interrupt(Exception):
    pass


def test_several_twins_per_episode_in_run_order_and_resumable(biso_ds, tmp_path):
    """num_twins=3: every source episode's twins follow each other (episode-major, so contiguous shards
    concatenate in run order), each twin is its own callback result, a skipped twin is listed without
    dropping its episode, and a run interrupted between twins of one episode resumes to the same dataset."""
    src = open_source("local/biso_small", biso_ds)
    calls: list[tuple[int, int]] = []

    def aug(ep: EpisodeData, twin: int) -> AugmentedEpisode | None:
        calls.append((ep.episode_index, twin))
        return None if (ep.episode_index, twin) == (1, 1) else every_sixth_state(ep, twin)

    ref = tmp_path / "ref"
    res = write_augmented(src, ref, "local/biso_twins", aug, num_twins=3, config=CFG, model=MODEL, progress=False)
    assert calls == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    assert (res.num_original_episodes, res.num_augmented_episodes, res.skipped_source_episodes) == (2, 5, [])
    prov = read_provenance(ref)
    assert prov["counts"]["twins_per_episode"] == 3
    assert prov["skipped"] == [{"source_episode": 1, "twin": 1, "reason": "augment callback returned None"}]
    twins = [(e["source_episode"], e["twin"]) for e in prov["episodes"] if e["augmented"]]
    assert twins == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 2)]
    out = open_source("local/biso_twins", ref)
    assert out.meta.total_episodes == 7
    for e in prov["episodes"][2:]:
        twin_ep, orig = out.read_episode(e["episode_index"]), src.read_episode(e["source_episode"])
        rows = [r["frame_index"] for r in e["replaced_frames"]]
        assert rows and all(t % REPLACEMENT_STEP == e["twin"] for t in rows)  # each twin its own phase
        own = np.tile(np.arange(orig.state.shape[1]) + e["twin"], (len(rows), 1))  # this twin's own frames
        np.testing.assert_array_equal(twin_ep.state[rows], own)
        kept = np.setdiff1d(np.arange(len(orig)), rows)
        np.testing.assert_array_equal(twin_ep.state[kept], orig.state[kept])  # NaN rows included (equal_nan)

    # Interrupted after the second twin of episode 0, resumed: the same provenance and episodes as one run.
    part = tmp_path / "part"

    def stop(source_episode: int, n_done: int) -> None:
        if n_done == 2:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        write_augmented(
            src,
            part,
            "local/biso_twins",
            aug,
            num_twins=3,
            config=CFG,
            model=MODEL,
            progress=False,
            on_episode_done=stop,
        )
    assert sorted(p.name for p in (staging_dir(part) / "episodes").iterdir()) == ["000000", "000000_twin01"]
    with pytest.raises(ResumeMismatchError, match="num_twins"):
        write_augmented(src, part, "local/biso_twins", aug, num_twins=2, config=CFG, model=MODEL, resume=True)
    calls.clear()
    res = write_augmented(src, part, "local/biso_twins", aug, num_twins=3, config=CFG, model=MODEL, resume=True)
    assert res.resumed_episodes == 2 and calls == [(0, 2), (1, 0), (1, 1), (1, 2)]
    assert read_provenance(part) == read_provenance(ref)
    resumed = open_source("local/biso_twins", part)
    for i in range(7):
        np.testing.assert_array_equal(resumed.read_episode(i).state, out.read_episode(i).state)


def test_existing_output_is_refused_unless_resume_or_overwrite(biso_ds, tmp_path):
    src = open_source("local/biso_small", biso_ds, episodes=[0])
    out = tmp_path / "out"
    write_augmented(src, out, "local/biso_aug2", every_sixth_state, augmented_only=True, progress=False)
    first = tree_hash(out)
    with pytest.raises(OutputExistsError, match="--resume"):
        write_augmented(src, out, "local/biso_aug2", every_sixth_state, progress=False)
    # Resuming a finished run with the same inputs is a no-op; with other inputs it is refused.
    res = write_augmented(src, out, "local/biso_aug2", every_sixth_state, augmented_only=True, resume=True)
    assert res.num_augmented_episodes == 1 and tree_hash(out) == first
    with pytest.raises(ResumeMismatchError):
        write_augmented(src, out, "local/biso_aug2", every_sixth_state, resume=True, config={"k": 3})
    res = write_augmented(src, out, "local/biso_aug2", every_sixth_state, overwrite=True, progress=False)
    assert res.num_original_episodes == 2 and LeRobotDataset("local/biso_aug2", root=out).meta.total_episodes == 3
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    with pytest.raises(OutputExistsError, match="not a LeRobot dataset"):
        write_augmented(src, precious, "local/x", every_sixth_state, overwrite=True)
    assert (precious / "thesis.tex").exists()
    with pytest.raises(ValueError, match="overlaps the source"):
        write_augmented(src, biso_ds / "aug", "local/x", every_sixth_state)


_KILLED_RUN = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, sys.argv[1])
    from test_dataset_io import every_sixth_state
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.dataset.writer import write_augmented

    def die(source_episode, n_done):
        if n_done == 1:
            os.kill(os.getpid(), signal.SIGKILL)  # a hard kill: no finally blocks, no finalize()

    src = open_source("local/sim_small", sys.argv[2])
    write_augmented(src, sys.argv[3], "local/sim_aug", every_sixth_state, config={"synthesizer": "identity", "k": 6,
                    "seed": 0}, model={"id": "identity", "sha256": "0" * 64}, progress=False, on_episode_done=die)
    """
)


def test_killed_run_resumes_to_the_same_result(sim_ds, sim_written, tmp_path):
    ref = sim_written[0]
    out = tmp_path / "resumed"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", _KILLED_RUN, str(Path(__file__).parent), str(sim_ds), str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    assert not out.exists(), "nothing may appear at the output root before the run completes"
    committed = sorted(p.name for p in (staging_dir(out) / "episodes").iterdir())
    assert committed == ["000000"], committed

    src = open_source("local/sim_small", sim_ds)
    with pytest.raises(OutputExistsError, match="--resume"):
        write_augmented(src, out, "local/sim_aug", every_sixth_state, config=CFG, model=MODEL, progress=False)
    with pytest.raises(ResumeMismatchError, match="config"):
        write_augmented(src, out, "local/sim_aug", every_sixth_state, config={**CFG, "k": 5}, model=MODEL, resume=True)
    res = write_augmented(src, out, "local/sim_aug", every_sixth_state, config=CFG, model=MODEL, resume=True)
    assert res.resumed_episodes == 1 and not staging_dir(out).exists()

    assert read_provenance(out) == read_provenance(ref)
    a, b = open_source("local/sim_aug", out), open_source("local/sim_aug", ref)
    assert a.meta.total_episodes == b.meta.total_episodes == 4
    for i in range(4):
        ea, eb = a.read_episode(i), b.read_episode(i)
        for key in ea.frames:
            np.testing.assert_array_equal(ea.frames[key], eb.frames[key], err_msg=f"episode {i} {key}")
    assert json.loads((out / "meta" / "stats.json").read_text()) == json.loads(
        (ref / "meta" / "stats.json").read_text()
    )
