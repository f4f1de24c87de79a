"""benchmarks/augmented_sets.py on real augmented sets of a recorded dataset (identity against warp)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from lerobot_dcoda.configs import AugmentConfig
from lerobot_dcoda.transform import DCodaTransform

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import augmented_sets  # noqa: E402
from _downstream.runner import content_digests  # noqa: E402


@pytest.fixture(scope="module")
def two_sets(lift_ball_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("sets")
    roots = {}
    for synth in ("identity", "warp"):
        cfg = AugmentConfig(
            repo_id=lift_ball_dataset.repo_id,
            root=lift_ball_dataset.root,
            output_root=str(out / synth),
            synthesizer=synth,
            episodes=[0],
        )
        DCodaTransform(cfg).run()
        roots[synth] = out / synth
    return Path(lift_ball_dataset.root), roots


def test_sets_differ_only_where_the_synthesizer_drew(two_sets):
    source, roots = two_sets
    res = augmented_sets.measure(source, {name: (root, root) for name, root in roots.items()})
    cams = res["cameras"]
    assert "observation.images.left_wrist" in cams and "observation.images.right_wrist" in cams
    _, _, replaced = augmented_sets.twin_map(roots["warp"])
    for name in ("identity", "warp"):
        st = res["sets"][name]
        assert st["replaced_frames"] == replaced > 0
        assert st["twin_frames"] > st["replaced_frames"]
        for cam in ("observation.images.left_wrist", "observation.images.right_wrist"):
            assert st[cam]["originals_identical_to_source"], (name, cam)
    for cam in ("observation.images.left_wrist", "observation.images.right_wrist"):
        # identity keeps the source image: only the twin's video re-encoding separates it from the source;
        # warp reprojects to the moved camera, a change several times that.
        ident, warp = res["sets"]["identity"][cam], res["sets"]["warp"][cam]
        assert ident["replaced_vs_source_mad"] < 0.5 * warp["replaced_vs_source_mad"], cam
        pair = res["between"]["identity|warp"][cam]
        assert pair["replaced_mad"] > 1.0 and pair["frames_differing"] >= replaced
        assert 0 < pair["replaced_share_of_training_frames"] < 1


def test_a_set_against_itself_differs_nowhere_and_mismatched_sets_are_refused(two_sets, lift_ball_dataset, tmp_path):
    source, roots = two_sets
    res = augmented_sets.measure(source, {"a": (roots["warp"], roots["warp"]), "b": (roots["warp"], roots["warp"])})
    for c in res["between"]["a|b"].values():
        assert c["replaced_mad"] == 0 and c["frames_differing"] == 0 and c["replaced_psnr"] is None
    # the digests name the bytes measured: one folder twice gives one digest, the source and another set not
    assert res["sets"]["a"]["digests"] == res["sets"]["b"]["digests"]
    warp_data = res["sets"]["a"]["digests"]["pixels"]["data_sha256"]
    assert warp_data not in (res["source_digests"]["data_sha256"], content_digests(roots["identity"])["data_sha256"])
    other = tmp_path / "ep1"
    cfg = AugmentConfig(
        repo_id=lift_ball_dataset.repo_id,
        root=lift_ball_dataset.root,
        output_root=str(other),
        synthesizer="identity",
        episodes=[1],
    )
    DCodaTransform(cfg).run()
    with pytest.raises(ValueError, match="same episodes"):
        augmented_sets.measure(source, {"warp": (roots["warp"], roots["warp"]), "ep1": (other, other)})


def test_detail_tells_a_blurrier_set_from_a_noisier_one(two_sets):
    import cv2
    import numpy as np

    source, roots = two_sets
    cams, eps = augmented_sets.load_episodes(source)
    frames = np.concatenate([e[cams[0]] for e in eps.values()])
    base = augmented_sets.detail(frames)
    blurred = np.stack([cv2.GaussianBlur(f, (5, 5), 1.0) for f in frames])
    noisy = np.clip(frames.astype(np.int16) + np.random.default_rng(0).integers(-8, 9, frames.shape), 0, 255)
    assert augmented_sets.detail(blurred) < 0.8 * base < base < augmented_sets.detail(noisy.astype(np.uint8))
    assert augmented_sets.detail(frames[:0]) is None
    # identity's replaced frames are the source re-encoded: the codec's slight smoothing only
    res = augmented_sets.measure(source, {"identity": (roots["identity"], roots["identity"])})
    for cam in cams:
        assert 0.85 < res["sets"]["identity"][cam]["replaced_detail_vs_source"] <= 1.02, cam
