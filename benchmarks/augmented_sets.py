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
provenance (``augmented/<method>/meta/dcoda.json``). ``--sets`` measures any augmented sets instead.

    python benchmarks/augmented_sets.py --config cpu64val --tasks coordinated_lift_tray --methods dcoda,dmd
    python benchmarks/augmented_sets.py --source DEMOS --sets identity=AUG1,warp=AUG2 --name mine
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import table, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
STATE = "observation.state"


class Frames:
    """One LeRobot dataset's camera frames (uint8 HWC) and states, looked up by (episode, frame index)."""

    def __init__(self, root: Path) -> None:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        self.ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
        self.cameras = sorted(k for k, f in self.ds.meta.features.items() if f["dtype"] in ("image", "video"))
        hf = self.ds.hf_dataset
        self.episode = np.array([int(x) for x in hf["episode_index"]])
        self.frame = np.array([int(x) for x in hf["frame_index"]])
        self.state = np.stack([np.asarray(s, dtype=np.float64) for s in hf[STATE]])
        self.row = {(e, f): i for i, (e, f) in enumerate(zip(self.episode, self.frame, strict=True))}
        self._cache: dict[int, dict[str, np.ndarray]] = {}

    def images(self, row: int) -> dict[str, np.ndarray]:
        if row not in self._cache:
            item = self.ds[row]
            self._cache[row] = {
                k: (item[k].numpy().transpose(1, 2, 0) * 255.0).round().clip(0, 255).astype(np.uint8)
                for k in self.cameras
            }
        return self._cache[row]


def _mad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


def _psnr(mses: list[float]) -> float | None:
    """PSNR of the pooled mean squared error (None where every frame is identical)."""
    mse = float(np.mean(mses)) if mses else 0.0
    return None if mse == 0 else 10.0 * math.log10(255.0**2 / mse)


def _mse(a: np.ndarray, b: np.ndarray) -> float:
    return float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean())


def twin_map(provenance: Path) -> tuple[dict[int, int], set[int], int]:
    """(twin episode → its source episode, original episodes, replaced-frame count) from ``meta/dcoda.json``."""
    prov = json.loads((provenance / "meta" / "dcoda.json").read_text())
    twins = {e["episode_index"]: e["source_episode"] for e in prov["episodes"] if e["augmented"]}
    originals = {e["episode_index"] for e in prov["episodes"] if not e["augmented"]}
    return twins, originals, int(prov["counts"]["replaced_frames"])


def measure(source: Path, sets: dict[str, tuple[Path, Path]]) -> dict:
    """Pixel and state differences of augmented sets (name → (pixels root, provenance root)) from one source."""
    src = Frames(source)
    loaded = {name: (Frames(pix), *twin_map(prov)) for name, (pix, prov) in sets.items()}
    cameras = sorted(set(src.cameras).intersection(*(f.cameras for f, *_ in loaded.values())))
    if not cameras:
        raise ValueError(f"no camera the source {source} and every set share: compare views of one layout")
    layouts = {name: (sorted(twins.items()), sorted(orig)) for name, (_, twins, orig, _) in loaded.items()}
    if len({json.dumps(v) for v in layouts.values()}) != 1:
        raise ValueError("the sets do not hold the same episodes (original and twin): augment them from one source")
    # The scale to read the differences against: how much consecutive frames of one demo differ.
    steps = [(r, r + 1) for r in range(len(src.episode) - 1) if src.episode[r] == src.episode[r + 1]]
    adjacent = {
        cam: float(np.mean([_mad(src.images(a)[cam], src.images(b)[cam]) for a, b in steps])) for cam in cameras
    }
    out: dict = {"source": str(source), "cameras": cameras, "source_adjacent_mad": adjacent, "sets": {}, "between": {}}
    replaced: dict[str, list[tuple[int, int]]] = {}  # set → [(its row, the source row)]
    copied: dict[str, list[tuple[int, int]]] = {}
    for name, (frames, twins, originals, count) in loaded.items():
        rep, cop = [], []
        for row, (ep, fi) in enumerate(zip(frames.episode, frames.frame, strict=True)):
            if ep in twins:
                srow = src.row[(twins[ep], fi)]
                moved = not np.allclose(frames.state[row], src.state[srow], atol=1e-6)
                (rep if moved else cop).append((row, srow))
        if len(rep) != count:
            raise ValueError(f"{name}: {len(rep)} twin frames have a changed state, its provenance says {count}")
        replaced[name], copied[name] = rep, cop
        orig_rows = [r for r, ep in enumerate(frames.episode) if ep in originals]
        stats = {"frames": len(frames.episode), "twin_frames": len(rep) + len(cop), "replaced_frames": len(rep)}
        for cam in cameras:
            rep_mad = [_mad(frames.images(r)[cam], src.images(s)[cam]) for r, s in rep]
            rep_mse = [_mse(frames.images(r)[cam], src.images(s)[cam]) for r, s in rep]
            cop_mad = [_mad(frames.images(r)[cam], src.images(s)[cam]) for r, s in cop]
            orig_same = all(
                np.array_equal(
                    frames.images(r)[cam], src.images(src.row[(int(frames.episode[r]), int(frames.frame[r]))])[cam]
                )
                for r in orig_rows
            )
            stats[cam] = {
                "replaced_vs_source_mad": float(np.mean(rep_mad)) if rep_mad else None,
                "replaced_vs_source_psnr": _psnr(rep_mse),
                "copied_vs_source_mad": float(np.mean(cop_mad)) if cop_mad else None,
                "originals_identical_to_source": orig_same,
            }
        out["sets"][name] = stats
    for a, b in itertools.combinations(loaded, 2):
        fa, fb = loaded[a][0], loaded[b][0]
        if not np.array_equal(fa.state, fb.state):
            raise ValueError(
                f"{a} and {b} differ in their states: not one sampler seed, their images are not comparable"
            )
        pair: dict = {}
        for cam in cameras:
            rep_mad = [_mad(fa.images(r)[cam], fb.images(r)[cam]) for r, _ in replaced[a]]
            rep_mse = [_mse(fa.images(r)[cam], fb.images(r)[cam]) for r, _ in replaced[a]]
            cop_mad = [_mad(fa.images(r)[cam], fb.images(r)[cam]) for r, _ in copied[a]]
            differing = sum(m > 0 for m in rep_mad) + sum(m > 0 for m in cop_mad)
            pair[cam] = {
                "replaced_mad": float(np.mean(rep_mad)) if rep_mad else None,
                "replaced_psnr": _psnr(rep_mse),
                "copied_mad": float(np.mean(cop_mad)) if cop_mad else None,
                "frames_differing": differing,
                "replaced_share_of_training_frames": len(replaced[a]) / len(fa.episode),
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
                "replaced share of set",
            ],
        )
    )
    for key, res in results.items():
        scale = ", ".join(f"{c.rsplit('.', 1)[-1]} {v:.2f}" for c, v in res["source_adjacent_mad"].items())
        print(f"{key}: consecutive source frames differ by {scale}")
    print("(mean absolute difference in 0–255 levels per pixel, over the frames named)")
    name = args.name or ("sets" if args.sets else args.config)
    write_result(f"augmented_sets_{name}", {"what": __doc__.split("\n\n")[0], "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
