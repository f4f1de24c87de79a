"""The learned synthesis model: real training on a recorded dataset, save / load, sampling, bad input (issue 4)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

TINY = [
    "--autoencoder-channels", "8", "16", "32",
    "--latent-channels", "4",
    "--denoiser-channels", "16", "32",
    "--autoencoder-batch-size", "8",
    "--autoencoder-crop", "32",
    "--batch-size", "4",
    "--pairs-per-frame", "1",
    "--log-every", "10",
    "--save-every", "40",
    "--num-inference-steps", "3",
    "--lr", "2e-3",
    "--progress", "false",
]  # fmt: skip


def _train(ds, out, *extra):
    from lerobot_dcoda.cli.main import main

    rc = main(["train-model", "--repo-id", ds.repo_id, "--root", ds.root, "--output-dir", str(out), *TINY, *extra])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def tiny_model(lift_ball_dataset, tmp_path_factory):
    """A tiny dcoda model trained for real (80 autoencoder + 200 denoiser steps) on two recorded episodes."""
    out = tmp_path_factory.mktemp("models") / "dcoda"
    return _train(lift_ball_dataset, out, "--autoencoder-steps", "80", "--denoiser-steps", "200", "--save-every", "100")


def _log(path):
    return [json.loads(line) for line in (path / "train_log.jsonl").read_text().splitlines()]


def test_training_loss_drops_and_model_is_complete(tiny_model):
    log = _log(tiny_model)
    losses = [r["train_loss"] for r in log if r["stage"] == "autoencoder" and "train_loss" in r]
    assert len(losses) == 8
    assert np.mean(losses[-2:]) < 0.8 * np.mean(losses[:2]), losses
    # the denoiser's loss on a fixed held-out batch (fixed noise and timesteps), before and after training
    fixed = [r["fixed_loss"] for r in log if r["stage"] == "denoiser_dcoda" and "fixed_loss" in r]
    assert len(fixed) == 3  # step 0, 100, 200
    # Most of a residual's v-target is unpredictable noise (for x0 independent of the conditioning the best
    # possible loss equals the initial one), so a few percent on a fixed batch is real learning.
    assert fixed[-1] < 0.95 * fixed[0], fixed
    info = json.loads((tiny_model / "model_index.json").read_text())
    assert info["variant"] == "dcoda" and info["image_size"] == [128, 128] and info["uses_depth"]
    assert info["robot_types"] == ["dcoda_bimanual_ur5e"]
    for sub in ("autoencoder", "denoiser"):
        assert (tiny_model / sub / "diffusion_pytorch_model.safetensors").is_file()
        assert (tiny_model / sub / "config.json").is_file()
    assert list((tiny_model / "samples").glob("denoiser_dcoda_*.png"))


def _perturbations(rng, n):
    """Camera-frame perturbations of 1-2 cm and a few degrees."""
    from scipy.spatial.transform import Rotation

    t = np.tile(np.eye(4), (n, 1, 1))
    d = rng.normal(size=(n, 3))
    t[:, :3, 3] = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.01, 0.02, (n, 1))
    t[:, :3, :3] = Rotation.from_rotvec(rng.uniform(-0.05, 0.05, (n, 3))).as_matrix()
    return t


def _batch(ds, n=6, seed=0):
    from lerobot_dcoda.dataset.reader import open_source
    from lerobot_dcoda.robots.profile import load_profile
    from lerobot_dcoda.synthesis import SynthesisBatch
    from lerobot_dcoda.synthesis.masks import episode_gripper_masks

    ep = open_source(ds.repo_id, ds.root).read_episode(0)
    prof = load_profile("dcoda_bimanual_ur5e")
    rows = np.arange(0, 6 * n, 6)
    rng = np.random.default_rng(seed)
    depth = {
        a: np.asarray(d).reshape(len(ep), 128, 128) for a, d in (("left", ep.left_depth), ("right", ep.right_depth))
    }
    masks = episode_gripper_masks({a: d for a, d in depth.items()})
    return SynthesisBatch(
        images={"left": ep.left_rgb[rows], "right": ep.right_rgb[rows]},
        perturbations={a: _perturbations(rng, n) for a in ("left", "right")},
        intrinsics={a: prof.arm(a).wrist_camera.intrinsics for a in ("left", "right")},
        depth={a: d[rows] for a, d in depth.items()},
        gripper_masks={a: m[rows] for a, m in masks.items()},
    )


def test_sampling_is_seeded_and_keeps_each_sample_with_its_conditioning(tiny_model, lift_ball_dataset):
    from lerobot_dcoda.synthesis import make_synthesizer

    syn = make_synthesizer("dcoda", model=str(tiny_model))
    assert syn.evals_per_pair == 3
    batch = _batch(lift_ball_dataset)
    a = syn(batch, seed=3)
    b = syn(_batch(lift_ball_dataset), seed=3)
    for arm in ("left", "right"):
        assert a.images[arm].shape == batch.images[arm].shape and a.images[arm].dtype == np.uint8
        np.testing.assert_array_equal(a.images[arm], b.images[arm])
        # the gripper is fixed in a wrist view: its pixels come back from the source exactly
        m = batch.gripper_masks[arm]
        assert m.any()
        np.testing.assert_array_equal(a.images[arm][m], batch.images[arm][m])
    # a batch in another order: every sample keeps its own conditioning (the reference misaligns them)
    perm = np.array([3, 0, 5, 1, 4, 2])
    p = syn(batch.take(perm), seed=3)
    for arm in ("left", "right"):
        m = batch.gripper_masks[arm][perm]
        np.testing.assert_array_equal(p.images[arm][m], batch.images[arm][perm][m])
    # identical noise for every sample: then a permuted batch gives the permuted outputs (up to float noise)
    from lerobot_dcoda.models.pipeline import SynthesisModel

    model = SynthesisModel.from_pretrained(tiny_model)
    src = torch.randn(6, 2, 4, 16, 16)
    base = src + 0.1 * torch.randn_like(src)
    valid = torch.rand(6, 2, 1, 16, 16)
    delta = torch.from_numpy(np.stack([batch.perturbations[a] for a in ("left", "right")], 1))
    noise = torch.randn(1, 2, 4, 16, 16).expand(6, -1, -1, -1, -1)
    z = model.generate(src, base, valid, delta, noise=noise)
    zp = model.generate(src[perm], base[perm], valid[perm], delta[perm], noise=noise)
    torch.testing.assert_close(zp, z[perm], atol=1e-4, rtol=1e-4)
    assert not torch.allclose(z[0], z[1], atol=1e-3)  # samples differ: conditioning is used


def test_bfloat16_sampling_is_seeded_and_matches_float32(tiny_model, lift_ball_dataset):
    """precision="bfloat16" (augment's auto on an AMX / AVX512-BF16 CPU) gives the float32 views up to rounding."""
    from lerobot_dcoda.synthesis import make_synthesizer
    from lerobot_dcoda.synthesis.metrics import psnr

    batch = _batch(lift_ball_dataset)
    fp32 = make_synthesizer("dcoda", model=str(tiny_model), precision="float32")(batch, seed=3)
    bf16 = make_synthesizer("dcoda", model=str(tiny_model), precision="bfloat16")
    a, b = bf16(batch, seed=3), bf16(_batch(lift_ball_dataset), seed=3)
    assert fp32.info["dtype"] == "torch.float32" and a.info["dtype"] == "torch.bfloat16"
    for arm in ("left", "right"):
        np.testing.assert_array_equal(a.images[arm], b.images[arm])  # deterministic under a seed
        holes = ~fp32.valid[arm]  # the model's own pixels (observed ones are the warp's in both)
        assert holes.any()
        assert psnr(a.images[arm], fp32.images[arm], holes) > 30.0
    with pytest.raises(ValueError, match="precision must be one of"):
        make_synthesizer("dcoda", model=str(tiny_model), precision="fp8")


def test_save_load_roundtrip_and_half_precision(tiny_model, tmp_path):
    from lerobot_dcoda.models.pipeline import SynthesisModel

    model = SynthesisModel.from_pretrained(tiny_model)
    model.save_pretrained(tmp_path / "half", half=True)
    again = SynthesisModel.from_pretrained(tmp_path / "half")
    x = torch.randn(2, 2, 4, 16, 16)
    delta = torch.eye(4).expand(2, 2, 4, 4).clone()
    delta[..., 0, 3] = 0.01
    noise = torch.randn_like(x)
    v = torch.ones(2, 2, 1, 16, 16)
    torch.testing.assert_close(
        model.generate(x, x, v, delta, noise=noise), again.generate(x, x, v, delta, noise=noise), atol=0.05, rtol=0.05
    )


def test_model_mismatch_errors(tiny_model):
    from lerobot_dcoda.models.pipeline import ModelMismatchError, SynthesisModel

    model = SynthesisModel.from_pretrained(tiny_model)
    model.check_compatible((128, 128), ["left", "right"], "dcoda_bimanual_ur5e")
    with pytest.raises(ModelMismatchError, match="trained on 128x128 wrist images, the dataset has 96x96"):
        model.check_compatible((96, 96), ["left", "right"], "dcoda_bimanual_ur5e")
    with pytest.raises(ModelMismatchError, match="robot_type is 'aloha'.*train-model"):
        model.check_compatible((128, 128), ["left", "right"], "aloha")
    with pytest.raises(ModelMismatchError, match="arms"):
        model.check_compatible((128, 128), ["left"], "dcoda_bimanual_ur5e")
    with pytest.raises(FileNotFoundError, match="not a D-CODA synthesis model"):
        SynthesisModel.from_pretrained(tiny_model / "samples")


def test_train_model_bad_input(lift_ball_dataset, tmp_path, tiny_model):
    from lerobot_dcoda.configs import TrainModelConfig
    from lerobot_dcoda.models.data import NotEnoughDataError
    from lerobot_dcoda.models.training import train_model

    ds = lift_ball_dataset
    with pytest.raises(NotEnoughDataError, match="needs at least 3"):
        train_model(
            TrainModelConfig(repo_id=ds.repo_id, root=ds.root, output_dir=str(tmp_path / "m"), holdout_episodes=2)
        )
    with pytest.raises(FileExistsError, match="--resume"):
        train_model(TrainModelConfig(repo_id=ds.repo_id, root=ds.root, output_dir=str(tiny_model)))
    with pytest.raises(ValueError, match="--mixed-precision must be no or bf16"):
        train_model(
            TrainModelConfig(repo_id=ds.repo_id, root=ds.root, output_dir=str(tmp_path / "m"), mixed_precision="fp8")
        )


def test_dmd_variant_and_resume(lift_ball_dataset, tiny_model, tmp_path, monkeypatch):
    """dmd: one network per arm on the dcoda model's autoencoder; a resumed run continues from its checkpoint."""
    from lerobot_dcoda.models import training
    from lerobot_dcoda.synthesis import make_synthesizer

    # the training clock stands still: the logged seconds are pure bookkeeping here, nothing is timed
    monkeypatch.setattr(training, "_now", lambda: 0.0)

    out = tmp_path / "dmd"
    common = ["--variant", "dmd", "--autoencoder", str(tiny_model), "--cache-dir", str(tiny_model / "cache")]
    _train(lift_ball_dataset, out, *common, "--denoiser-steps", "40")
    assert (out / "denoiser_left").is_dir() and (out / "denoiser_right").is_dir()
    # the checkpoint carries the training seconds so far; a resume continues that count (not a timing: a
    # known count is planted, and the resumed log must start from it)
    state = out / "checkpoints" / "denoiser_dmd" / "state.pt"
    ck = torch.load(state, weights_only=False)
    first = ck["extra"]["sec"]
    assert first == [r["sec"] for r in _log(out) if "sec" in r][-1]
    ck["extra"]["sec"] = 1e6
    torch.save(ck, state)
    _train(lift_ball_dataset, out, *common, "--denoiser-steps", "60", "--resume")
    steps = [r["step"] for r in _log(out) if r["stage"] == "denoiser_dmd" and "train_loss" in r]
    assert steps == [10, 20, 30, 40, 50, 60]  # 40 steps, then 20 more: not restarted from 0
    secs = [r["sec"] for r in _log(out) if r["stage"] == "denoiser_dmd" and "sec" in r]
    # bookkeeping, not a timing: the first run's entry is the count it checkpointed, and the resumed run's
    # continues from the (planted) checkpointed count instead of restarting at 0
    assert len(secs) == 2 and secs[0] == first and secs[1] >= 1e6
    assert secs == [0.0, 1e6]  # with the clock frozen: exactly the checkpointed count, continued
    syn = make_synthesizer("dmd", model=str(out))
    assert syn.evals_per_pair == 6
    res = syn(_batch(lift_ball_dataset, n=2))
    assert res.images["left"].shape == (2, 128, 128, 3)
    with pytest.raises(ValueError, match="is a 'dmd' model"):
        make_synthesizer("dcoda", model=str(out))


def test_augment_with_the_learned_model(lift_ball_dataset, tiny_model, tmp_path, capsys):
    """`augment --synthesizer dcoda --model DIR`: twins written, model provenance (id, hash) recorded."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_dcoda.cli.main import main
    from lerobot_dcoda.dataset.reader import SourceDataset
    from lerobot_dcoda.models.pipeline import directory_hash

    ds = lift_ball_dataset
    out = tmp_path / "aug"
    rc = main(
        ["augment", "--repo-id", ds.repo_id, "--root", ds.root, "--output-repo-id", "local/aug_dcoda",
         "--output-root", str(out), "--synthesizer", "dcoda", "--model", str(tiny_model), "--augmented-only",
         "--num-inference-steps", "2"]
    )  # fmt: skip
    assert rc == 0
    meta = json.loads((out / "meta" / "dcoda.json").read_text())
    assert meta["model"]["sha256"] == directory_hash(tiny_model) and meta["model"]["variant"] == "dcoda"
    # the sampler's steps as asked (the model's own default is 3), recorded with the run
    assert meta["model"]["evals_per_pair"] == 2 and meta["config"]["augment"]["num_inference_steps"] == 2
    aug = LeRobotDataset("local/aug_dcoda", root=out)
    src = LeRobotDataset(ds.repo_id, root=ds.root)
    assert aug.meta.total_episodes == src.meta.total_episodes
    assert aug.meta.total_frames == src.meta.total_frames
    # --synthesis-seed: other sampling noise for the same perturbations: the same states and actions, the same
    # replaced frames, other images on them (the yardstick benchmarks/augmented_sets.py reads synthesizers by)
    out_b = tmp_path / "aug_noise"
    rc = main(
        ["augment", "--repo-id", ds.repo_id, "--root", ds.root, "--output-repo-id", "local/aug_dcoda_b",
         "--output-root", str(out_b), "--synthesizer", "dcoda", "--model", str(tiny_model), "--augmented-only",
         "--num-inference-steps", "2", "--synthesis-seed", "1"]
    )  # fmt: skip
    assert rc == 0
    meta_b = json.loads((out_b / "meta" / "dcoda.json").read_text())
    assert meta_b["config"]["augment"]["synthesis_seed"] == 1 and meta["config"]["augment"]["synthesis_seed"] is None
    a_eps = list(SourceDataset("local/aug_dcoda", root=out))
    b_eps = list(SourceDataset("local/aug_dcoda_b", root=out_b))
    moved = 0
    for ea, eb, rec in zip(a_eps, b_eps, [e for e in meta["episodes"] if e["augmented"]], strict=True):
        np.testing.assert_array_equal(ea.state, eb.state)
        np.testing.assert_array_equal(ea.action, eb.action)
        rows = [r["frame_index"] for r in rec["replaced_frames"]]
        assert rows
        for key in (ea.layout.left_wrist_key, ea.layout.right_wrist_key):
            diff = np.abs(ea.frames[key][rows].astype(np.int16) - eb.frames[key][rows].astype(np.int16))
            moved += int(diff.mean() > 0.5)
    assert moved == 2 * len(a_eps)  # every twin's both wrist views drew other images
    # a --model that is no model is refused before any work (nothing written)
    rc = main(
        ["augment", "--repo-id", ds.repo_id, "--root", ds.root, "--output-root", str(tmp_path / "aug2"),
         "--synthesizer", "dcoda", "--model", str(tmp_path / "nowhere")]
    )  # fmt: skip
    assert rc == 1 and not (tmp_path / "aug2").exists()
    rc = main(
        ["augment", "--repo-id", ds.repo_id, "--root", ds.root, "--output-root", str(tmp_path / "aug3"),
         "--synthesizer", "dcoda", "--model", str(tiny_model), "--num-inference-steps", "0"]
    )  # fmt: skip
    assert rc == 1 and not (tmp_path / "aug3").exists()
    assert "num_inference_steps must be a whole number >= 1" in capsys.readouterr().err


def test_fine_tune_from_a_trained_model(lift_ball_dataset, tiny_model, tmp_path):
    """--init: the autoencoder, its latent scale and the residual scale stay those the denoiser was trained at.

    Trained with --mixed-precision bf16 (autocast): the steps run and the losses stay finite; its pairs carry
    augment's masks (--gripper-masks hybrid --held-object-masks true).
    """
    from lerobot_dcoda.models.pipeline import SynthesisModel

    out = _train(
        lift_ball_dataset, tmp_path / "ft", "--init", str(tiny_model), "--autoencoder-steps", "0",
        "--denoiser-steps", "20", "--cache-dir", str(tmp_path / "cache"), "--mixed-precision", "bf16",
        "--gripper-masks", "hybrid", "--held-object-masks", "true",
    )  # fmt: skip
    losses = [r[k] for r in _log(out) if r["stage"] == "denoiser_dcoda" for k in ("loss", "train_loss") if k in r]
    assert losses and np.isfinite(losses).all()
    base, ft = SynthesisModel.from_pretrained(tiny_model), SynthesisModel.from_pretrained(out)
    assert ft.info.residual_scale == base.info.residual_scale
    assert ft.autoencoder.config.scaling_factor == base.autoencoder.config.scaling_factor
    for a, b in zip(base.autoencoder.parameters(), ft.autoencoder.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    moved = [
        not torch.equal(a, b)
        for a, b in zip(base.denoisers["joint"].parameters(), ft.denoisers["joint"].parameters(), strict=True)
    ]
    assert any(moved)  # the denoiser was trained further
    assert ft.info.training["init"] == str(tiny_model)
    assert ft.info.training["config"]["mixed_precision"] == "bf16"
    assert ft.info.training["config"]["held_object_masks"] is True  # augment's masks in its pairs
    assert ft.info.training["config"]["gripper_masks"] == "hybrid"


def test_refining_the_decoder_keeps_the_latent_space_and_the_denoisers(lift_ball_dataset, tiny_model, tmp_path):
    """--autoencoder-train decoder: only the decoder moves, so the init's denoiser still fits the latents and the
    run writes a whole model; its reconstructions of the training frames get closer to the frames."""
    from lerobot_dcoda.configs import TrainModelConfig
    from lerobot_dcoda.models.data import load_frames
    from lerobot_dcoda.models.pipeline import SynthesisModel
    from lerobot_dcoda.models.training import train_model
    from lerobot_dcoda.synthesis.metrics import psnr

    out = _train(
        lift_ball_dataset, tmp_path / "dec", "--init", str(tiny_model), "--autoencoder-train", "decoder",
        "--autoencoder-steps", "60", "--autoencoder-lr", "5e-4", "--denoiser-steps", "0",
        "--decoder-extra-blocks", "1",
    )  # fmt: skip
    base, ref = SynthesisModel.from_pretrained(tiny_model), SynthesisModel.from_pretrained(out)
    for a, b in zip(base.autoencoder.encoder.parameters(), ref.autoencoder.encoder.parameters(), strict=True):
        assert torch.equal(a, b)
    assert ref.autoencoder.config.decoder_layers_per_block == 3  # the tiny decoder's 2 blocks per stage, plus 1
    for a, b in zip(base.denoisers["joint"].parameters(), ref.denoisers["joint"].parameters(), strict=True):
        assert torch.equal(a, b)
    assert ref.autoencoder.config.scaling_factor == base.autoencoder.config.scaling_factor
    assert ref.info.residual_scale == base.info.residual_scale and ref.info.variant == "dcoda"
    assert ref.info.training["autoencoder_refinement"]["config"]["autoencoder_train"] == "decoder"
    assert len(ref.info.training["autoencoder_refinements"]) == 1

    # a refinement of the refinement (growing the decoder again) keeps the first record; a model given
    # that autoencoder (the dmd bundle's route) inherits the history instead of recording its own run
    again = _train(
        lift_ball_dataset, tmp_path / "dec2", "--init", str(out), "--autoencoder-train", "decoder",
        "--autoencoder-steps", "10", "--denoiser-steps", "0", "--decoder-extra-blocks", "1",
        "--balance-datasets", "true",
    )  # fmt: skip
    twice = SynthesisModel.from_pretrained(again)
    history = twice.info.training["autoencoder_refinements"]
    assert [h["config"]["balance_datasets"] for h in history] == [False, True]
    assert history[0] == ref.info.training["autoencoder_refinements"][0]
    assert twice.autoencoder.config.decoder_layers_per_block == 4
    given = _train(
        lift_ball_dataset, tmp_path / "given", "--init", str(tiny_model), "--autoencoder", str(again),
        "--denoiser-steps", "0",
    )  # fmt: skip
    assert SynthesisModel.from_pretrained(given).info.training["autoencoder_refinements"] == history
    # new denoisers trained on the refined autoencoder carry its history too (fine-tune with the AE kept)
    tuned = _train(
        lift_ball_dataset, tmp_path / "tuned", "--init", str(again), "--autoencoder-steps", "0",
        "--denoiser-steps", "5", "--scene-motion", "kinematic",
    )  # fmt: skip
    tuned_info = SynthesisModel.from_pretrained(tuned).info.training
    assert tuned_info["autoencoder_refinements"] == history and tuned_info["pair_scene_motion"] is True

    frames = load_frames([(lift_ball_dataset.repo_id, lift_ball_dataset.root)], holdout_episodes=1)
    imgs = torch.from_numpy(frames.rgb["left"][::4])
    z = base.autoencoder.encode_images(imgs)
    torch.testing.assert_close(z, ref.autoencoder.encode_images(imgs))  # the same latents
    before = psnr(base.autoencoder.decode_images(z).numpy(), imgs.numpy())
    after = psnr(ref.autoencoder.decode_images(z).numpy(), imgs.numpy())
    assert after > before + 0.2, (before, after)

    with pytest.raises(ValueError, match="--init"):
        train_model(
            TrainModelConfig(
                repo_id=lift_ball_dataset.repo_id,
                root=lift_ball_dataset.root,
                output_dir=str(tmp_path / "x"),
                autoencoder_train="decoder",
            )
        )


def test_a_grown_decoder_starts_as_the_decoder_it_grew_from():
    """Extra residual blocks start as the identity: growing changes capacity, not the reconstructions."""
    from lerobot_dcoda.models.autoencoder import WristAutoencoder

    torch.manual_seed(0)
    ae = WristAutoencoder(latent_channels=4, block_out_channels=(8, 16, 32)).eval()
    grown = ae.grown_decoder(2).eval()
    assert len(list(grown.decoder)) == len(list(ae.decoder)) + 2 * 3
    z = torch.randn(2, 4, 16, 16)
    torch.testing.assert_close(grown.decode(z), ae.decode(z), rtol=0, atol=1e-6)
    x = torch.rand(2, 3, 128, 128) * 2 - 1
    torch.testing.assert_close(grown.encode(x), ae.encode(x), rtol=0, atol=0)
    with pytest.raises(ValueError, match="--autoencoder-train decoder"):
        from lerobot_dcoda.configs import TrainModelConfig
        from lerobot_dcoda.models.training import train_model

        train_model(TrainModelConfig(repo_id="local/x", decoder_extra_blocks=1))


def test_balanced_weights_draw_every_dataset_equally():
    from lerobot_dcoda.models.data import balanced_weights

    dataset = np.array([0] * 10 + [1] * 30 + [2] * 5)
    w = balanced_weights(dataset)
    assert w.sum() == pytest.approx(1.0)
    for d in range(3):
        assert w[dataset == d].sum() == pytest.approx(1 / 3)
