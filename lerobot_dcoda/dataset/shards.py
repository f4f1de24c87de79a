"""Merge the shard datasets of ``augment --num-shards N --shard-index I`` into the dataset one run would give.

Why this works: every shard is a finished LeRobot dataset holding the twins of one contiguous block of the
selected source episodes, and each twin depends only on its own source episode and the seed (the writer's
per-episode determinism; contact calibration uses the whole selection's first episodes in every shard). So
LeRobot's ``aggregate_datasets`` over [source, shard 0, shard 1, ...] (stream-copied videos, LeRobot's
aggregated stats) yields the same episodes, frames and images as one run over [source, twin, twin, ...],
and ``meta/dcoda.json`` is rebuilt from the shards' per-episode records with the single run's fingerprint.

Before anything is written the shards are checked: each is a D-CODA shard of the given source (same dataset
identity apart from where it lay on the shard's machine), all share one config, model and layout, and their
episode blocks are disjoint and together exactly the run's selection. The result is assembled in a hidden
sibling directory and moved into place when complete, as the writer does.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .conventions import LayoutOverrides
from .reader import SourceDataset
from .writer import (
    DEFAULT_COPIED_META,
    PROVENANCE,
    OutputExistsError,
    WriteResult,
    _assemble,
    _check_paths,
    _digest,
    _encoders,
    _provenance,
    _result,
    read_provenance,
    run_fingerprint,
    staging_dir,
    to_plain,
    write_json,
)

# Where a run wrote or read its data: legitimately different between shards run on different machines.
_LOCATION_KEYS = ("root", "output_repo_id", "output_root")


class ShardMismatchError(ValueError):
    """The shards do not belong to one run of one source, or do not cover its episodes exactly once."""


def _source_identity(described: dict[str, Any]) -> dict[str, Any]:
    """The source's identity without its local path (shards may have read copies at other paths)."""
    return {k: v for k, v in described.items() if k != "root"}


def _run_config(config: dict[str, Any]) -> dict[str, Any]:
    """A shard's config without its shard bookkeeping and locations: what must agree between all shards."""
    out = {k: v for k, v in config.items() if k != "shard"}
    out["augment"] = {k: v for k, v in config.get("augment", {}).items() if k not in _LOCATION_KEYS}
    return out


def shard_layout_overrides(shard_roots: Sequence[str | Path]) -> LayoutOverrides | None:
    """The layout overrides (camera keys, joint indices) the shards were made with, to open the source alike."""
    for root in shard_roots:
        path = Path(root) / PROVENANCE
        if path.is_file():
            aug = read_provenance(root).get("config", {}).get("augment", {})
            return LayoutOverrides(
                left_wrist_key=aug.get("left_wrist_key"),
                right_wrist_key=aug.get("right_wrist_key"),
                left_state_indices=aug.get("left_state_indices"),
                right_state_indices=aug.get("right_state_indices"),
            )
    return None  # no shard has provenance: load_shards reports which directory is not a shard


def load_shards(shard_roots: Sequence[str | Path], source: SourceDataset) -> list[tuple[Path, dict[str, Any]]]:
    """Read and validate the shards' provenance; return ``(root, provenance)`` sorted by shard index."""
    if not shard_roots:
        raise ShardMismatchError("no shards given; pass --shards DIR0 DIR1 ... (every shard of the run)")
    shards: list[tuple[Path, dict[str, Any]]] = []
    for root in shard_roots:
        root = Path(root).resolve()
        if not (root / PROVENANCE).is_file():
            if staging_dir(root).exists():
                raise ShardMismatchError(
                    f"shard {root} is unfinished (still running, or interrupted: finish it with the same augment "
                    "command plus --resume)"
                )
            raise ShardMismatchError(f"{root} is not a D-CODA shard dataset: it has no {PROVENANCE}")
        prov = read_provenance(root)
        if "shard" not in prov.get("config", {}):
            raise ShardMismatchError(
                f"{root} is a D-CODA dataset but not a shard (made without --num-shards); nothing to merge"
            )
        shards.append((root, prov))
    shards.sort(key=lambda s: s[1]["config"]["shard"]["index"])

    want = _source_identity(to_plain(source.describe()))
    first_root, first = shards[0]
    for root, prov in shards:
        have = _source_identity(prov["source"])
        if have != want:
            diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
            raise ShardMismatchError(
                f"{root} was made from another source than {source.repo_id} at {source.root} (differs in {diff})"
            )
        for part, norm in (("config", _run_config), ("model", dict), ("layout", dict)):
            if norm(prov[part]) != norm(first[part]):
                a, b = norm(prov[part]), norm(first[part])
                diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                raise ShardMismatchError(
                    f"{root} and {first_root} were made with a different {part} (differs in {diff}); "
                    "all shards must come from one augment command that differs only in --shard-index"
                )

    meta = first["config"]["shard"]
    num_shards, selected = int(meta["num_shards"]), [int(e) for e in meta["selected_episodes"]]
    indices = [int(p["config"]["shard"]["index"]) for _, p in shards]
    duplicates = sorted({i for i in indices if indices.count(i) > 1})
    if duplicates:
        raise ShardMismatchError(f"shard index(es) {duplicates} given more than once")
    missing = sorted(set(range(num_shards)) - set(indices))
    if missing:
        raise ShardMismatchError(f"incomplete: shard(s) {missing} of {num_shards} are missing")
    seen: dict[int, int] = {}
    for _, prov in shards:
        sh = prov["config"]["shard"]
        for ep in sh["episodes"]:
            if ep in seen:
                raise ShardMismatchError(f"episode {ep} is in shard {seen[ep]} and in shard {sh['index']}")
            seen[ep] = sh["index"]
    covered = [ep for _, prov in shards for ep in prov["config"]["shard"]["episodes"]]
    if covered != selected:
        lost = sorted(set(selected) - set(covered))
        raise ShardMismatchError(
            f"the shards cover episodes {covered}, the run selected {selected}" + (f" (missing {lost})" if lost else "")
        )
    for root, prov in shards:
        if prov["augmented_source_episodes"] != prov["config"]["shard"]["episodes"]:
            raise ShardMismatchError(f"{root}: its episodes disagree with its shard bookkeeping; re-run that shard")
    return shards


def merge_shards(
    source: SourceDataset,
    shard_roots: Sequence[str | Path],
    out_root: str | Path,
    repo_id: str,
    *,
    output_root_arg: str | None = None,
    source_root_arg: str | None = None,
    augmented_only: bool = False,
    overwrite: bool = False,
    copy_meta: Sequence[str] = DEFAULT_COPIED_META,
) -> WriteResult:
    """Assemble ``source`` (unless ``augmented_only``) and the shards' twins at ``out_root`` as one dataset.

    ``source`` must be opened on the whole dataset (its episode selection is taken from the shards).
    ``output_root_arg`` / ``source_root_arg`` are the paths as the user gave them, recorded in the merged
    config where a single run records its own ``--output-root`` / ``--root``.
    """
    t0 = time.perf_counter()
    out_root = Path(out_root).resolve()
    _check_paths(source, out_root)
    shards = load_shards(shard_roots, source)
    for root, _ in shards:
        if root == out_root or out_root in root.parents or root in out_root.parents:
            raise ValueError(f"output {out_root} overlaps the shard {root}; choose a separate --output-root")
    if out_root.exists() and any(out_root.iterdir()):
        if not (out_root / "meta" / "info.json").is_file():
            raise OutputExistsError(f"{out_root} exists and is not a LeRobot dataset; refusing to write over it")
        if not overwrite:
            raise OutputExistsError(f"Output dataset {out_root} already exists; pass --overwrite to replace it")

    first = shards[0][1]
    selected = [int(e) for e in first["config"]["shard"]["selected_episodes"]]
    source.episode_indices = selected  # the run's selection: the provenance lists it as the augmented episodes
    config = {k: v for k, v in first["config"].items() if k != "shard"}
    augment = dict(config["augment"])
    augment.update(
        repo_id=source.repo_id,
        root=source_root_arg,
        output_repo_id=repo_id,
        output_root=output_root_arg,
        augmented_only=augmented_only,
    )
    config["augment"] = augment
    num_twins = int(first["counts"].get("twins_per_episode", 1))
    # The fingerprint a single run with these arguments computes (see write_augmented).
    fingerprint = run_fingerprint(source, repo_id, augmented_only, config, first["model"], num_twins)
    if fingerprint["layout"] != first["layout"]:
        raise ShardMismatchError("the source's detected layout differs from the shards'; open it with their overrides")
    records: dict[tuple[int, int], dict[str, Any]] = {}
    for _, prov in shards:
        for ep in prov["episodes"]:
            if ep.get("augmented"):
                key = (int(ep["source_episode"]), int(ep.get("twin", 0)))
                records[key] = {k: v for k, v in ep.items() if k != "episode_index"}
        # a shard written before twins existed lists only whole skipped episodes (one twin each)
        skipped = prov.get("skipped") or [{"source_episode": e, "twin": 0} for e in prov["skipped_source_episodes"]]
        for rec in skipped:
            key = (int(rec["source_episode"]), int(rec["twin"]))
            records[key] = {"source_episode": key[0], "twin": key[1], "augmented": False, "reason": rec.get("reason")}

    stage = staging_dir(out_root)
    shutil.rmtree(stage, ignore_errors=True)  # merging is derived work: nothing in a stale stage is worth keeping
    final_dir = stage / "final"
    stage.mkdir(parents=True)
    _assemble(source, [root for root, _ in shards], final_dir, repo_id, augmented_only, _encoders(source)[2])
    for name in copy_meta:
        src_file = source.root / "meta" / name
        if src_file.is_file():
            shutil.copy2(src_file, final_dir / "meta" / name)
    provenance = _provenance(source, fingerprint, _digest(fingerprint), records, augmented_only, num_twins)
    provenance["merged_from_shards"] = [
        {
            "index": prov["config"]["shard"]["index"],
            "num_shards": prov["config"]["shard"]["num_shards"],
            "episodes": prov["config"]["shard"]["episodes"],
            "root": str(root),
            "fingerprint": prov["fingerprint"],
        }
        for root, prov in shards
    ]
    write_json(final_dir / PROVENANCE, provenance)
    if out_root.exists():
        os.replace(out_root, stage / "replaced")
    os.replace(final_dir, out_root)
    shutil.rmtree(stage)
    return _result(out_root, repo_id, provenance, 0, time.perf_counter() - t0)
