"""`lerobot-dcoda record` writes a LeRobot v3 dataset that LeRobot reloads offline."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from gym_dcoda import rig
from lerobot_dcoda.cli.main import main
from lerobot_dcoda.configs import RecordConfig
from lerobot_dcoda.dataset.record import OutputExistsError, record, record_staging_dir


def _load(cfg: RecordConfig) -> LeRobotDataset:
    return LeRobotDataset(cfg.repo_id, root=cfg.root, video_backend="pyav")


def test_dataset_reloads_with_the_right_layout(lift_ball_dataset):
    ds = _load(lift_ball_dataset)
    assert ds.meta.total_episodes == 2 and ds.fps == 10
    assert ds.meta.robot_type == "dcoda_bimanual_ur5e"
    assert ds.meta.features["observation.state"]["names"] == list(rig.STATE_NAMES)
    assert ds.meta.features["action"]["names"][0] == "left_shoulder_pan"
    assert set(ds.meta.depth_keys) == {"observation.images.left_wrist_depth", "observation.images.right_wrist_depth"}
    item = ds[5]
    assert item["observation.images.left_wrist"].shape == (3, 128, 128)
    assert item["observation.images.front"].shape == (3, 128, 128)
    assert item["observation.state"].shape == (14,) and item["action"].shape == (14,)
    assert item["task"] == "Lift the ball with both arms."
    lengths = [ep["length"] for ep in ds.meta.episodes]
    assert sum(lengths) == ds.num_frames and all(60 < n <= 110 for n in lengths)


def test_depth_is_metric_and_plausible(lift_ball_dataset):
    ds = _load(lift_ball_dataset)
    depth = ds[0]["observation.images.left_wrist_depth"].numpy()  # LeRobot returns millimetres by default
    # Fingertips are a few centimetres from the lens, the far wall a few metres.
    assert 20 < depth.min() < 150 and 500 < depth.max() < 5000


def test_sim_ground_truth_is_recorded(lift_ball_dataset):
    ds = _load(lift_ball_dataset)
    contact = np.stack([ds[i]["sim.contact"].numpy() for i in range(len(ds))])
    assert contact[:5].sum() == 0, "no contact while approaching"
    assert (contact.sum(1) == 2).any(), "both grippers touch the ball while lifting"
    pose = ds[0]["sim.camera_pose.left_wrist"].numpy().reshape(4, 4)
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-5)
    rig_meta = json.loads((Path(lift_ball_dataset.root) / "meta" / "dcoda_rig.json").read_text())
    assert rig_meta["intrinsics"]["left_wrist"]["width"] == 128
    assert rig_meta["state_names"] == list(rig.STATE_NAMES)


def test_existing_root_is_refused_then_resumed(lift_ball_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(lift_ball_dataset.root, root)
    cfg = RecordConfig(num_episodes=1, repo_id=lift_ball_dataset.repo_id, root=str(root))
    with pytest.raises(OutputExistsError, match="--resume"):
        record(cfg)
    cfg.resume = True
    record(cfg)
    ds = LeRobotDataset(cfg.repo_id, root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 3
    meta = json.loads((root / "meta" / "dcoda_record.json").read_text())
    seeds = [e["seed"] for e in meta["episodes"]]
    assert len(set(seeds)) == 3, "a resumed run must not repeat seeds"
    # Source episodes untouched, new one appended: frame 0 of episode 0 is unchanged.
    orig = _load(lift_ball_dataset)
    np.testing.assert_array_equal(ds[0]["observation.state"].numpy(), orig[0]["observation.state"].numpy())
    # a dataset left without its episode index (killed before finalize) cannot be extended, and says so
    shutil.rmtree(root / "meta" / "episodes")
    with pytest.raises(ValueError, match="no finalized episodes.*--overwrite"):
        record(cfg)


def test_cli_record_without_depth_front_camera_and_as_images(tmp_path, capsys):
    root = tmp_path / "imgs"
    rc = main(
        [
            "record",
            "--num-episodes",
            "1",
            "--repo-id",
            "local/imgs",
            "--root",
            str(root),
            "--no-depth",
            "--video=false",
            "--sim-ground-truth=false",
            "--wrist-size",
            "64",
            "--front-size",
            "0",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "episodes 1" in out and str(root) in out
    ds = LeRobotDataset("local/imgs", root=root)
    assert ds.meta.features["observation.images.left_wrist"]["dtype"] == "image"
    assert not ds.meta.depth_keys and "sim.state" not in ds.meta.features
    assert ds[0]["observation.images.left_wrist"].shape == (3, 64, 64)
    assert "observation.images.front" not in ds.meta.features  # --front-size 0: wrist cameras only
    # The existing dataset is refused without --overwrite, replaced with it.
    assert main(["record", "--num-episodes", "1", "--repo-id", "local/imgs", "--root", str(root)]) == 1
    assert "already exists" in capsys.readouterr().err


def test_a_recording_killed_mid_run_keeps_its_episodes_and_resumes(tmp_path):
    """SIGKILL (an OOM kill, a session's end) runs no ``finally``: the episodes finished before it must survive."""
    root = tmp_path / "killed"
    argv = ["--task", "coordinated_lift_ball", "--num-episodes", "3", "--repo-id", "local/killed", "--root", str(root)]
    argv += ["--no-depth", "--sim-ground-truth=false", "--wrist-size", "48", "--front-size", "0"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "lerobot_dcoda.cli.main", "record", *argv], env=env)
    first = record_staging_dir(root) / "episodes" / "000000"
    while not first.is_dir() and proc.poll() is None:  # killed as soon as one episode is committed
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.is_dir(), "the first episode was never committed"
    assert not root.exists(), "nothing is at the output path until the dataset is complete"
    again = RecordConfig(task="coordinated_lift_ball", num_episodes=3, repo_id="local/killed", root=str(root))
    with pytest.raises(OutputExistsError, match="interrupted recording.*--resume"):
        record(again)
    assert main(["record", *argv, "--resume"]) == 0
    ds = LeRobotDataset("local/killed", root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 3, "resuming continues the interrupted run to its 3 episodes"
    meta = json.loads((root / "meta" / "dcoda_record.json").read_text())
    seeds = [e["seed"] for e in meta["episodes"]]
    assert len(set(seeds)) == 3 and seeds == sorted(seeds)
    assert [e["episode_index"] for e in meta["episodes"]] == [0, 1, 2]
    assert not record_staging_dir(root).exists()
    lengths = [ep["length"] for ep in ds.meta.episodes]
    assert sum(lengths) == ds.num_frames and ds[ds.num_frames - 1]["episode_index"].item() == 2
