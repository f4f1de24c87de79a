"""A human-readable summary of a LeRobot dataset on disk (what ``info`` and ``record`` print)."""

from __future__ import annotations

import json
import os
from pathlib import Path


def describe(repo_id: str, root: str | Path | None) -> str:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # describing a local dataset must never download
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from .record import RECORD_META, RIG_META, default_root

    root = Path(root) if root else default_root(repo_id)
    if not (root / "meta" / "info.json").exists():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json missing); check --root / --repo-id.")
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    lines = [
        f"dataset   {repo_id}",
        f"root      {root}",
        f"robot     {meta.robot_type}   fps {meta.fps}   episodes {meta.total_episodes}   frames {meta.total_frames}",
        "features:",
    ]
    for key, ft in meta.features.items():
        extra = " (depth)" if (ft.get("info") or {}).get("is_depth_map") else ""
        lines.append(f"  {key:<36} {ft['dtype']:<8} {tuple(ft['shape'])}{extra}")
    if (root / RIG_META).exists():
        rig = json.loads((root / RIG_META).read_text())
        intr = rig["intrinsics"]["left_wrist"]
        lines.append(
            f"rig       {rig['robot_type']} (meta/dcoda_rig.json); wrist intrinsics fx={intr['fx']:.1f} "
            f"cx={intr['cx']:.1f} cy={intr['cy']:.1f} at {intr['width']}x{intr['height']}"
        )
    if (root / RECORD_META).exists():
        rec = json.loads((root / RECORD_META).read_text())
        n_ok = sum(a["success"] for a in rec["attempts"])
        lines.append(f"recorded  task {rec['config']['task']}: expert success {n_ok}/{len(rec['attempts'])} attempts")
    if (root / "meta" / "dcoda.json").exists():
        prov = json.loads((root / "meta" / "dcoda.json").read_text())
        aug = prov.get("config", {}).get("augment", {})
        lines.append(
            f"augmented D-CODA from {prov.get('source', {}).get('repo_id')} with synthesizer {aug.get('synthesizer')!r}"
            f" (k={aug.get('k')}, seed={aug.get('seed')}): {json.dumps(prov.get('counts', {}))} (meta/dcoda.json)"
        )
    return "\n".join(lines)
