"""``lerobot-dcoda train [--dcoda.<field>=...] <any lerobot-train option>``: augment (cached), then ``lerobot-train``.

Every option that does not start with ``--dcoda.`` goes to LeRobot's ``lerobot-train`` unchanged, so
this is a drop-in replacement. The ``dcoda`` group takes the fields of ``lerobot-dcoda augment``
(``--dcoda.synthesizer=warp --dcoda.k=6 ...``), on the command line or as a ``dcoda:`` section of the
``--config_path`` training config file. The augmented dataset is cached under
``$HF_LEROBOT_HOME/dcoda_cache/<hash>``, keyed by the source dataset's metadata and the augment
config, so a second run with the same inputs trains on the same data without recomputing it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from ..configs import AugmentConfig
from .args import normalize_args

PREFIX = "--dcoda."
CACHE_EXCLUDED = {"output_repo_id", "output_root", "resume", "overwrite", "push_to_hub", "private"}
CACHE_EXCLUDED |= {"num_shards", "shard_index", "device"}  # refused below / how, not what: keys stay valid


def _value(args: list[str], name: str) -> str | None:
    for i, a in enumerate(args):
        if a.startswith(f"--{name}="):
            return a.split("=", 1)[1]
        if a == f"--{name}" and i + 1 < len(args):
            return args[i + 1]
    return None


def split_args(argv: list[str]) -> tuple[dict, list[str], dict | None]:
    """(dcoda overrides, lerobot-train args, parsed config file or None)."""
    dcoda: dict = {}
    rest: list[str] = []
    it = iter(range(len(argv)))
    for i in it:
        a = argv[i]
        if a.startswith(PREFIX):
            key, eq, val = a[len(PREFIX) :].partition("=")
            if not eq:
                val = argv[i + 1]
                next(it, None)
            dcoda[key.replace("-", "_")] = val
        else:
            rest.append(a)
    config = None
    path = _value(rest, "config_path")
    if path:
        import yaml

        config = yaml.safe_load(Path(path).read_text())
    return dcoda, rest, config


def augment_config(dcoda: dict, train_args: list[str], config: dict | None) -> AugmentConfig:
    import draccus

    fields = dict((config or {}).get("dcoda") or {})
    ds = (config or {}).get("dataset") or {}
    fields.setdefault("repo_id", _value(train_args, "dataset.repo_id") or ds.get("repo_id"))
    fields.setdefault("root", _value(train_args, "dataset.root") or ds.get("root"))
    fields.update(dcoda)
    args = normalize_args(AugmentConfig, [f"--{k}={v}" for k, v in fields.items() if v is not None])
    return draccus.parse(config_class=AugmentConfig, args=args)


def cache_key(cfg: AugmentConfig) -> str:
    from ..dataset.reader import open_source

    src = open_source(cfg.repo_id, cfg.root)
    meta = Path(src.root) / "meta"
    h = hashlib.sha256()
    h.update(
        json.dumps(
            {k: v for k, v in dataclasses.asdict(cfg).items() if k not in CACHE_EXCLUDED}, sort_keys=True
        ).encode()
    )
    for name in ("info.json", "stats.json", "tasks.parquet"):
        if (meta / name).exists():
            h.update((meta / name).read_bytes())
    from ..synthesis.base import LEARNED

    if cfg.synthesizer in LEARNED:  # a retrained / fine-tuned model is a different augmentation
        from ..models.pipeline import directory_hash, resolve_model_path

        h.update(directory_hash(resolve_model_path(cfg.model, cfg.synthesizer)).encode())
    return h.hexdigest()[:16]


def main(argv: list[str]) -> None:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    from ..transform import DCodaTransform

    dcoda, train_args, config = split_args(argv)
    cfg = augment_config(dcoda, train_args, config)
    if not cfg.repo_id:
        raise ValueError("give the source dataset as --dataset.repo_id=ID [--dataset.root=DIR] (or in the config file)")
    if cfg.num_shards > 1:
        raise ValueError("train augments the whole dataset; run `augment --num-shards` + `merge-shards` yourself")
    key = cache_key(cfg)
    name = cfg.repo_id.replace("/", "__")
    cfg.output_repo_id = f"{cfg.repo_id}_dcoda_{key}"
    cfg.output_root = str(Path(HF_LEROBOT_HOME) / "dcoda_cache" / f"{name}_{key}")
    if (Path(cfg.output_root) / "meta" / "dcoda.json").exists():
        print(f"lerobot-dcoda train: reusing the cached augmented dataset {cfg.output_root}")
    else:
        DCodaTransform(cfg).run()
    train_args = [a for a in train_args if not a.startswith(("--dataset.repo_id", "--dataset.root"))]
    tmp = None
    if config is not None and "dcoda" in config:  # lerobot-train rejects unknown sections: strip ours
        path = _value(train_args, "config_path")
        import yaml

        tmp = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)  # noqa: SIM115 (outlives this block)
        yaml.safe_dump({k: v for k, v in config.items() if k != "dcoda"}, tmp)
        tmp.close()
        train_args = [a if a != path else tmp.name for a in train_args]
        train_args = [f"--config_path={tmp.name}" if a.startswith("--config_path=") else a for a in train_args]
    cmd = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train",
        f"--dataset.repo_id={cfg.output_repo_id}", f"--dataset.root={cfg.output_root}", *train_args,
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    try:
        proc = subprocess.run(cmd, env=env)
    finally:
        if tmp is not None:
            os.unlink(tmp.name)
    if proc.returncode != 0:
        raise RuntimeError(f"lerobot-train failed (exit {proc.returncode})")
