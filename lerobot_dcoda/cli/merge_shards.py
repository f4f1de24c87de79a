"""``lerobot-dcoda merge-shards --repo-id SRC [--root DIR] --shards DIR0 DIR1 ... --output-repo-id DST
--output-root DIR [--augmented-only] [--overwrite]``: one dataset from the shards of ``augment --num-shards``."""

from __future__ import annotations

from ..configs import MergeShardsConfig
from .args import parse


def split_shards(argv: list[str]) -> tuple[list[str], list[str] | None]:
    """Take ``--shards A B C`` (space separated, as shells expand ``shard_*``) out of ``argv`` for draccus.

    draccus only reads a list as one ``[a,b]`` value; ``--shards=[a,b]`` and config files still go through it.
    """
    rest: list[str] = []
    shards: list[str] | None = None
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in ("--shards", "--shards=") or (arg.startswith("--shards=") and not arg[9:].startswith("[")):
            shards = [] if shards is None else shards
            if "=" in arg and arg[9:]:
                shards.append(arg[9:])
            i += 1
            while i < len(argv) and not argv[i].startswith("--"):
                shards.append(argv[i])
                i += 1
            continue
        rest.append(arg)
        i += 1
    return rest, shards


def main(argv: list[str]) -> None:
    from ..dataset.reader import open_source
    from ..dataset.shards import merge_shards, shard_layout_overrides

    rest, shards = split_shards(argv)
    cfg = parse(MergeShardsConfig, rest, prog="lerobot-dcoda merge-shards")
    if shards is not None:
        cfg.shards = shards
    if not cfg.repo_id:
        raise ValueError("--repo-id is required (the source dataset the shards were made from)")
    if not cfg.shards:
        raise ValueError("--shards DIR0 DIR1 ... is required (every shard dataset of the run)")
    if not cfg.output_root:
        raise ValueError("--output-root is required (where the merged dataset is written)")
    # Open the source as the shards did (same camera-key / joint-index overrides, recorded in their config).
    source = open_source(cfg.repo_id, cfg.root, overrides=shard_layout_overrides(cfg.shards))
    repo_id = cfg.output_repo_id or f"{cfg.repo_id}_dcoda"
    result = merge_shards(
        source,
        cfg.shards,
        cfg.output_root,
        repo_id,
        output_root_arg=cfg.output_root,
        source_root_arg=cfg.root,
        augmented_only=cfg.augmented_only,
        overwrite=cfg.overwrite,
    )
    print(
        f"merged {len(cfg.shards)} shard(s) of {cfg.repo_id} -> {result.repo_id} at {result.root}\n"
        f"  episodes: {result.num_original_episodes} original + {result.num_augmented_episodes} augmented "
        f"({result.provenance['counts']['replaced_frames']} replaced states); {result.seconds:.0f} s"
    )
