"""How far apart two augmented sets of one source are, in the frames a policy is trained on.

The downstream comparison of synthesizers (``dcoda`` against ``dmd``) trains ACT on original ∪ augmented sets
that share the source episodes, the sampled perturbations and the relabelled states and actions (the same
sampler seed, as the paper's Bimanual DMD baseline does): they differ only in the replaced frames' images. A
downstream gap between two synthesizers can only come from that difference, so this measures it in pixels,
beside the other changes the sets carry: each synthesized view's change from its source frame, and the lossy
re-encoding of the twins' copied frames (a video dataset re-encodes every frame of a new episode).

Pixels are read from what the policy trains on: by default the downstream harness's policy view of each
method (``outputs/downstream/<config>/<task>/policy_view/<method>``, the wrist cameras at the policy's size)
against the view of ``none`` (the source demos), with the twin-to-source mapping from the augmented set's
provenance (``augmented/<method>/meta/dcoda.json``); ``benchmarks/downstream.py --config cpu64val --methods
none,dcoda,dmd --prepare-only`` builds them without training anything. ``--sets`` measures any augmented sets
instead.

    python benchmarks/augmented_sets.py --config cpu64val --tasks coordinated_lift_tray --methods dcoda,dmd
    python benchmarks/augmented_sets.py --source DEMOS --sets identity=AUG1,warp=AUG2 --name mine
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import table, write_result  # noqa: E402
from _downstream.runner import content_digests  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def load_episodes(root: Path) -> tuple[list[str], dict[int, dict[str, np.ndarray]]]:
    """The wrist cameras' names and every episode's wrist frames (uint8) and state, by the project's reader."""
    from lerobot_dcoda.dataset.reader import SourceDataset

    ds = SourceDataset(f"local/{root.name}", root=root)
    cams = [ds.layout.left_wrist_key, ds.layout.right_wrist_key]
    out = {}
    for ep in ds:
        out[ep.episode_index] = {k: ep.frames[k] for k in cams} | {"state": ep.state.astype(np.float64)}
    return cams, out


def _stack(eps: dict[int, dict[str, np.ndarray]], rows: list[tuple[int, int]], key: str) -> np.ndarray:
    return np.stack([eps[e][key][f] for e, f in rows]) if rows else np.zeros((0, 1, 1, 3), np.uint8)


def _mad(a: np.ndarray, b: np.ndarray) -> float | None:
    """Mean absolute difference in 0-255 levels per pixel (None over no frames)."""
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean()) if len(a) else None


def _psnr(a: np.ndarray, b: np.ndarray) -> float | None:
    """PSNR of the frames pooled (None where nothing differs: identical sets or no frames)."""
    from lerobot_dcoda.synthesis.metrics import psnr

    value = psnr(a, b) if len(a) else float("inf")
    return value if np.isfinite(value) else None


def detail(frames: np.ndarray) -> float | None:
    """Mean |4-neighbour Laplacian| per pixel and channel, in 0-255 levels: the image's fine detail.

    A synthesizer that smooths (a denoiser's regression to the mean) lowers it; one that adds texture or
    noise raises it. Read as a ratio to the same frames' sources, it says whether a set is a blurrier or a
    noisier version of the demos, which a mean difference from the source cannot tell apart.
    """
    if not len(frames):
        return None
    x = frames.astype(np.float32)
    lap = 4 * x[:, 1:-1, 1:-1] - x[:, :-2, 1:-1] - x[:, 2:, 1:-1] - x[:, 1:-1, :-2] - x[:, 1:-1, 2:]
    return float(np.abs(lap).mean())


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or not b else a / b


def twin_map(provenance: Path) -> tuple[dict[int, int], set[int], int]:
    """(twin episode → its source episode, original episodes, replaced-frame count) from ``meta/dcoda.json``."""
    prov = json.loads((provenance / "meta" / "dcoda.json").read_text())
    twins = {e["episode_index"]: e["source_episode"] for e in prov["episodes"] if e["augmented"]}
    originals = {e["episode_index"] for e in prov["episodes"] if not e["augmented"]}
    return twins, originals, int(prov["counts"]["replaced_frames"])


def measure(source: Path, sets: dict[str, tuple[Path, Path]]) -> dict:
    """Pixel and state differences of augmented sets (name → (pixels root, provenance root)) from one source."""
    cameras, src = load_episodes(source)
    loaded = {name: (load_episodes(pix)[1], *twin_map(prov)) for name, (pix, prov) in sets.items()}
    layouts = {name: (sorted(twins.items()), sorted(orig)) for name, (_, twins, orig, _) in loaded.items()}
    if len({json.dumps(v) for v in layouts.values()}) != 1:
        raise ValueError("the sets do not hold the same episodes (original and twin): augment them from one source")
    # The scale to read the differences against: how much consecutive frames of one demo differ.
    adjacent = {
        cam: _mad(
            np.concatenate([e[cam][1:] for e in src.values()]), np.concatenate([e[cam][:-1] for e in src.values()])
        )
        for cam in cameras
    }
    out: dict = {"source": str(source), "cameras": cameras, "source_adjacent_mad": adjacent, "sets": {}, "between": {}}
    # The bytes measured, digested as the downstream harness digests a built folder: a rerun of this script on
    # sets rebuilt elsewhere says by a compare whether they are the very same sets, before any figure is read.
    out["source_digests"] = content_digests(source)
    # (twin episode, frame) and its (source episode, frame), split by whether the state was replaced
    replaced: dict[str, list[tuple[int, int]]] = {}
    copied: dict[str, list[tuple[int, int]]] = {}
    sources: dict[str, list[tuple[int, int]]] = {}
    for name, (eps, twins, originals, count) in loaded.items():
        rep, cop = [], []
        for ep, sep in sorted(twins.items()):
            moved = ~np.isclose(eps[ep]["state"], src[sep]["state"], atol=1e-6).all(axis=1)
            rep += [(ep, f) for f in np.flatnonzero(moved)]
            cop += [(ep, f) for f in np.flatnonzero(~moved)]
        if len(rep) != count:
            raise ValueError(f"{name}: {len(rep)} twin frames have a changed state, its provenance says {count}")
        replaced[name], copied[name] = rep, cop
        sources[name] = [(twins[e], f) for e, f in rep + cop]
        n_rep = len(rep)
        stats = {"frames": sum(len(e["state"]) for e in eps.values()), "twin_frames": len(rep + cop)}
        stats["replaced_frames"] = n_rep
        pix, prov = sets[name]
        pix_digests = content_digests(pix)  # --sets reads pixels and provenance from one folder: hash it once
        stats["digests"] = {"pixels": pix_digests, "provenance": pix_digests if prov == pix else content_digests(prov)}
        for cam in cameras:
            mine, theirs = _stack(eps, rep + cop, cam), _stack(src, sources[name], cam)
            # each replaced frame's mean change from its source: their mean is the set's, their SD how unevenly
            # the change is spread over the frames (frames are equal in size, so the mean of means is exact)
            change = np.abs(mine[:n_rep].astype(np.int16) - theirs[:n_rep].astype(np.int16))
            per_frame = change.reshape(n_rep, -1).mean(axis=1)
            replaced_detail = detail(mine[:n_rep])
            stats[cam] = {
                "replaced_vs_source_mad": float(per_frame.mean()) if n_rep else None,
                "replaced_vs_source_mad_sd": float(per_frame.std()) if n_rep else None,
                "replaced_detail": replaced_detail,
                "replaced_detail_vs_source": _ratio(replaced_detail, detail(theirs[:n_rep])),
                "copied_detail_vs_source": _ratio(detail(mine[n_rep:]), detail(theirs[n_rep:])),
                "replaced_vs_source_psnr": _psnr(mine[:n_rep], theirs[:n_rep]),
                "copied_vs_source_mad": _mad(mine[n_rep:], theirs[n_rep:]),
                "originals_identical_to_source": all(np.array_equal(eps[e][cam], src[e][cam]) for e in originals),
            }
        out["sets"][name] = stats
    for a, b in itertools.combinations(loaded, 2):
        ea, eb = loaded[a][0], loaded[b][0]
        if any(not np.array_equal(ea[e]["state"], eb[e]["state"]) for e in ea):
            raise ValueError(
                f"{a} and {b} differ in their states: not one sampler seed, their images are not comparable"
            )
        n_rep, total = len(replaced[a]), sum(len(e["state"]) for e in ea.values())
        pair: dict = {}
        for cam in cameras:
            xa, xb = _stack(ea, replaced[a] + copied[a], cam), _stack(eb, replaced[a] + copied[a], cam)
            per_frame = np.abs(xa.astype(np.int16) - xb.astype(np.int16)).reshape(len(xa), -1).max(axis=1)
            pair[cam] = {
                "replaced_mad": _mad(xa[:n_rep], xb[:n_rep]),
                "replaced_psnr": _psnr(xa[:n_rep], xb[:n_rep]),
                "replaced_detail_ratio": _ratio(detail(xa[:n_rep]), detail(xb[:n_rep])),
                "copied_mad": _mad(xa[n_rep:], xb[n_rep:]),
                "frames_differing": int((per_frame > 0).sum()),
                "replaced_share_of_training_frames": n_rep / total,
            }
        out["between"][f"{a}|{b}"] = pair
    return out


def _fmt(x: float | None, spec: str) -> str:
    return "—" if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="cpu64val", help="downstream config whose work dir holds the sets")
    parser.add_argument("--work-dir", help="default: outputs/downstream/<config>")
    parser.add_argument("--tasks", default="coordinated_lift_tray")
    parser.add_argument("--methods", default="dcoda,dmd")
    parser.add_argument("--source", help="with --sets: the source dataset's root")
    parser.add_argument("--sets", help="name=root,... augmented sets (each with meta/dcoda.json) of --source")
    parser.add_argument("--name", help="result name suffix (default: the config)")
    args = parser.parse_args(argv)
    runs: dict[str, tuple[Path, dict[str, tuple[Path, Path]]]] = {}
    if args.sets:
        if not args.source:
            parser.error("--sets needs --source, the dataset the sets were augmented from")
        sets = {n: (Path(p), Path(p)) for n, p in (s.split("=", 1) for s in args.sets.split(","))}
        runs["sets"] = (Path(args.source), sets)
    else:
        work = Path(args.work_dir or REPO / "outputs" / "downstream" / args.config)
        for task in args.tasks.split(","):
            d = work / task
            sets = {m: (d / "policy_view" / m, d / "augmented" / m) for m in args.methods.split(",")}
            missing = [str(p) for pair in sets.values() for p in pair if not p.is_dir()]
            if missing or not (d / "policy_view" / "none").is_dir():
                sys.exit(
                    f"missing {missing or [str(d / 'policy_view' / 'none')]}: run benchmarks/downstream.py "
                    f"--config {args.config} --tasks {task} for these methods first (it builds them)"
                )
            runs[task] = (d / "policy_view" / "none", sets)
    results = {key: measure(src, sets) for key, (src, sets) in runs.items()}
    rows = []
    for key, res in results.items():
        for name, st in res["sets"].items():
            for cam in res["cameras"]:
                c = st[cam]
                rows.append(
                    [
                        key,
                        name,
                        cam.rsplit(".", 1)[-1],
                        f"{st['replaced_frames']}/{st['frames']}",
                        _fmt(c["replaced_vs_source_mad"], ".2f"),
                        _fmt(c["copied_vs_source_mad"], ".2f"),
                        _fmt(c["replaced_detail_vs_source"], ".3f"),
                        "yes" if c["originals_identical_to_source"] else "no",
                    ]
                )
    print(
        table(
            rows,
            [
                "task",
                "set",
                "camera",
                "replaced / frames",
                "|replaced − source|",
                "|copied − source|",
                "detail replaced / source",
                "originals exact",
            ],
        )
    )
    rows = []
    for key, res in results.items():
        for pair, per_cam in res["between"].items():
            for cam, c in per_cam.items():
                rows.append(
                    [
                        key,
                        pair.replace("|", " vs "),
                        cam.rsplit(".", 1)[-1],
                        _fmt(c["replaced_mad"], ".2f"),
                        _fmt(c["replaced_psnr"], ".1f"),
                        _fmt(c["copied_mad"], ".3f"),
                        _fmt(c["replaced_detail_ratio"], ".3f"),
                        f"{c['replaced_share_of_training_frames']:.1%}",
                    ]
                )
    print()
    print(
        table(
            rows,
            [
                "task",
                "sets",
                "camera",
                "|a − b| replaced",
                "PSNR a vs b (dB)",
                "|a − b| copied",
                "detail a / b replaced",
                "replaced share of set",
            ],
        )
    )
    for key, res in results.items():
        scale = ", ".join(f"{c.rsplit('.', 1)[-1]} {v:.2f}" for c, v in res["source_adjacent_mad"].items())
        print(f"{key}: consecutive source frames differ by {scale}")
    print("(mean absolute difference in 0–255 levels per pixel, over the frames named; detail: mean |Laplacian|)")
    name = args.name or ("sets" if args.sets else args.config)
    write_result(f"augmented_sets_{name}", {"what": __doc__.split("\n\n")[0], "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
