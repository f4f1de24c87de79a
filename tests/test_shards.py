"""Scale-out: `augment --num-shards N --shard-index I` on each shard, then `merge-shards`, equals one run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_dcoda.cli.main import main
from lerobot_dcoda.cli.merge_shards import split_shards
from lerobot_dcoda.configs import AugmentConfig
from lerobot_dcoda.dataset.reader import open_source
from lerobot_dcoda.dataset.writer import read_provenance
from lerobot_dcoda.transform import DCodaTransform, recorded_config, shard_episodes

# identity keeps the test fast; the same test passes with "warp" (seeded per episode, so also shard-independent).
SYNTH = "identity"
OUT_ID = "local/test_lift_ball_dcoda"


@pytest.fixture(scope="module")
def runs(lift_ball_dataset, tmp_path_factory):
    """One single run and one 2-shard run + merge (shards passed out of order) of the same source and seed."""
    base = tmp_path_factory.mktemp("shards")
    src = ["--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    single = base / "single"
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id,
        root=lift_ball_dataset.root,
        output_repo_id=OUT_ID,
        output_root=str(single),
        synthesizer=SYNTH,
    )
    DCodaTransform(cfg).run()
    shards = [base / f"shard{i}" for i in range(2)]
    for i, out in enumerate(shards):
        args = ["augment", *src, "--output-root", str(out), "--synthesizer", SYNTH]
        assert main([*args, "--num-shards", "2", "--shard-index", str(i)]) == 0
    merged = base / "merged"
    args = ["merge-shards", *src, "--shards", str(shards[1]), str(shards[0])]
    assert main([*args, "--output-repo-id", OUT_ID, "--output-root", str(merged)]) == 0
    return single, shards, merged


def test_shard_blocks_are_contiguous_and_cover_the_selection():
    eps = [3, 4, 7, 8, 9, 12, 13]
    blocks = [shard_episodes(eps, 3, i) for i in range(3)]
    assert blocks == [[3, 4, 7], [8, 9], [12, 13]]
    assert sum(blocks, []) == eps
    with pytest.raises(ValueError, match="exceeds"):
        shard_episodes([0, 1], 3, 0)
    with pytest.raises(ValueError, match="shard-index"):
        shard_episodes(eps, 2, 2)


def test_shards_flag_takes_space_separated_directories():
    rest, shards = split_shards(["--repo-id", "x", "--shards", "a", "b/c", "--augmented-only"])
    assert rest == ["--repo-id", "x", "--augmented-only"] and shards == ["a", "b/c"]
    assert split_shards(["--shards=[a,b]"]) == (["--shards=[a,b]"], None)  # draccus list syntax passes through


def test_each_shard_holds_its_block_of_twins_only(runs):
    _, shards, _ = runs
    for i, root in enumerate(shards):
        prov = read_provenance(root)
        assert prov["config"]["shard"] == {"index": i, "num_shards": 2, "episodes": [i], "selected_episodes": [0, 1]}
        assert prov["augmented_only"] and prov["counts"]["original_episodes"] == 0
        assert LeRobotDataset("x", root=root).meta.total_episodes == 1


def test_merged_shards_equal_a_single_run(runs):
    single, _, merged = runs
    a = LeRobotDataset(OUT_ID, root=single, video_backend="pyav")
    b = LeRobotDataset(OUT_ID, root=merged, video_backend="pyav")
    assert b.meta.total_episodes == a.meta.total_episodes == 4
    assert b.num_frames == a.num_frames
    assert b.meta.features == a.meta.features and b.fps == a.fps and b.meta.robot_type == a.meta.robot_type
    for ep in range(4):
        ea, eb = a.meta.episodes[ep], b.meta.episodes[ep]
        assert (ea["length"], ea["dataset_from_index"]) == (eb["length"], eb["dataset_from_index"])
    cols = ["action", "observation.state", "episode_index", "frame_index", "index", "timestamp", "task_index"]
    for col in cols:
        np.testing.assert_array_equal(np.asarray(b.hf_dataset[col]), np.asarray(a.hf_dataset[col]), err_msg=col)
    sa, sb = a.meta.stats, b.meta.stats
    assert sa.keys() == sb.keys()
    for key in sa:
        for stat in sa[key]:
            np.testing.assert_allclose(sb[key][stat], sa[key][stat], rtol=1e-5, atol=1e-6, err_msg=f"{key} {stat}")
    # Every decoded frame of the twins' wrist cameras (what augmentation rewrites), depth included. The originals
    # are the source's stream-copied videos in both, their parquet columns compared above.
    ra, rb = open_source(OUT_ID, single), open_source(OUT_ID, merged)
    wrists = [k for k in ra.meta.video_keys if "wrist" in k]
    assert len(wrists) == 4
    for ep in (2, 3):
        span = slice(a.meta.episodes[ep]["dataset_from_index"], a.meta.episodes[ep]["dataset_to_index"])
        ts = np.asarray(a.hf_dataset["timestamp"][span], dtype=np.float64)
        for key in wrists:
            fa, fb = ra._decode_video(key, ep, ts), rb._decode_video(key, ep, ts)
            diff = np.abs(fa.astype(np.float64) - fb.astype(np.float64))
            tol = 1e-3 if key in ra.meta.depth_keys else 2.0  # metres / uint8 levels: video-codec tolerance
            assert len(fa) == len(ts) and diff.max() <= tol, (ep, key, diff.max())


def test_merged_provenance_equals_a_single_run_but_for_shard_bookkeeping(runs):
    single, shards, merged = runs
    pa, pb = read_provenance(single), read_provenance(merged)
    assert [s["index"] for s in pb.pop("merged_from_shards")] == [0, 1]
    assert pa["config"]["augment"]["output_root"] == str(single)
    assert pb["config"]["augment"]["output_root"] == str(merged)
    for p in (pa, pb):  # the two outputs lie at different paths, which the fingerprint also covers
        p["config"]["augment"].pop("output_root")
        p.pop("fingerprint")
    assert pb == pa
    assert "num_shards" not in pa["config"]["augment"] and "resume" not in pa["config"]["augment"]


def test_merge_refuses_incomplete_duplicated_or_mismatched_shards(lift_ball_dataset, runs, tmp_path, capsys):
    single, shards, _ = runs
    src = ["--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]

    def merge(*dirs: Path) -> str:
        out = ["--output-root", str(tmp_path / "m")]
        assert main(["merge-shards", *src, "--shards", *map(str, dirs), *out]) == 1
        assert not (tmp_path / "m").exists()
        return capsys.readouterr().err

    assert "shard(s) [1] of 2 are missing" in merge(shards[0])
    assert "more than once" in merge(shards[0], shards[0], shards[1])
    assert "not a shard" in merge(single, shards[1])
    assert "no meta/dcoda.json" in merge(tmp_path)
    (tmp_path / "busy").mkdir()
    (tmp_path / ".busy.dcoda-partial").mkdir()  # a shard still being written (or killed): its staging sibling
    assert "--resume" in merge(shards[0], tmp_path / "busy")

    def tampered(name: str, edit, shard: int = 1) -> Path:
        root = tmp_path / name
        shutil.copytree(shards[shard], root)
        prov = read_provenance(root)
        edit(prov)
        (root / "meta" / "dcoda.json").write_text(json.dumps(prov))
        return root

    other_seed = tampered("seed", lambda p: p["config"]["augment"].update(seed=1))
    assert "different config" in merge(shards[0], other_seed)
    other_src = tampered("src", lambda p: p["source"].update(total_frames=p["source"]["total_frames"] + 1))
    assert "another source" in merge(shards[0], other_src)

    def overlap(p: dict) -> None:
        p["config"]["shard"]["episodes"] = [0]
        p["augmented_source_episodes"] = [0]

    assert "in shard 0 and in shard 1" in merge(shards[0], tampered("overlap", overlap))
    wider = tampered("wider", lambda p: p["config"]["shard"].update(selected_episodes=[0, 1, 2]), shard=0)
    assert "(missing [2])" in merge(wider, shards[1])


def test_run_control_flags_are_not_part_of_the_recorded_config():
    """--resume / --num-shards say how a run is carried out: a resumed or sharded run must fingerprint alike."""
    plain = recorded_config(AugmentConfig(repo_id="a/b"))
    assert recorded_config(AugmentConfig(repo_id="a/b", resume=True, num_shards=4, shard_index=3)) == plain


def test_shards_of_a_several_twin_run_merge_to_the_single_run(lift_ball_dataset, tmp_path):
    """--num-twins 2 with shards: each shard makes its episodes' twins in run order, the merge equals one run."""
    src = ["--repo-id", lift_ball_dataset.repo_id, "--root", lift_ball_dataset.root]
    common = ["--synthesizer", SYNTH, "--num-twins", "2", "--augmented-only"]
    single = tmp_path / "single"
    assert main(["augment", *src, *common, "--output-repo-id", OUT_ID, "--output-root", str(single)]) == 0
    shards = [tmp_path / f"shard{i}" for i in range(2)]
    for i, out in enumerate(shards):
        shard = ["--num-shards", "2", "--shard-index", str(i)]
        assert main(["augment", *src, *common, "--output-root", str(out), *shard]) == 0
    merged = tmp_path / "merged"
    args = ["merge-shards", *src, "--shards", str(shards[0]), str(shards[1]), "--augmented-only"]
    assert main([*args, "--output-repo-id", OUT_ID, "--output-root", str(merged)]) == 0
    pa, pb = read_provenance(single), read_provenance(merged)
    assert [(e["source_episode"], e["twin"]) for e in pb["episodes"]] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    pb.pop("merged_from_shards")
    for p in (pa, pb):
        p["config"]["augment"].pop("output_root")
        p.pop("fingerprint")
    assert pb == pa
    a = LeRobotDataset(OUT_ID, root=single, video_backend="pyav")
    b = LeRobotDataset(OUT_ID, root=merged, video_backend="pyav")
    assert a.meta.total_episodes == b.meta.total_episodes == 4
    for col in ("observation.state", "action", "episode_index", "frame_index"):
        np.testing.assert_array_equal(np.asarray(b.hf_dataset[col]), np.asarray(a.hf_dataset[col]), err_msg=col)
