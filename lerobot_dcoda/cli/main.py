"""``lerobot-dcoda <verb> [flags]``: one console script, one thin module per verb."""

from __future__ import annotations

import sys

from .. import __version__

VERBS = {
    "record": ("lerobot_dcoda.cli.record", "record scripted-expert demos from the simulator as a LeRobotDataset"),
    "info": ("lerobot_dcoda.cli.info", "describe a dataset, or list the simulator's tasks"),
    "augment": ("lerobot_dcoda.cli.augment", "the D-CODA transform: augmented LeRobotDataset from a bimanual one"),
    "train-model": (
        "lerobot_dcoda.cli.train_model",
        "train / fine-tune the synthesis model (dcoda, dmd) on LeRobot datasets",
    ),
    "merge-shards": ("lerobot_dcoda.cli.merge_shards", "one dataset from the shards of `augment --num-shards`"),
    "train": ("lerobot_dcoda.cli.train", "augment (cached) then lerobot-train; takes every lerobot-train option"),
    "visualize": ("lerobot_dcoda.cli.visualize", "PNG sheets of original vs augmented wrist pairs, state coverage"),
    "eval": ("lerobot_dcoda.cli.eval", "evaluate a trained LeRobot policy in the simulator (lerobot-eval)"),
}


def _usage() -> str:
    lines = [f"lerobot-dcoda {__version__}: D-CODA augmentation for bimanual LeRobot datasets", "", "verbs:"]
    lines += [f"  {verb:<12} {help_}" for verb, (_, help_) in VERBS.items()]
    lines += ["", "Run `lerobot-dcoda <verb> --help` for a verb's flags (dashes or underscores, --config_path FILE)."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in {"-h", "--help", "help"}:
        print(_usage())
        return 0
    if argv[0] == "--version":
        print(__version__)
        return 0
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        print(f"Unknown verb {verb!r}.\n\n{_usage()}", file=sys.stderr)
        return 2
    import importlib

    module = importlib.import_module(VERBS[verb][0])
    try:
        module.main(rest)
    except (ValueError, FileExistsError, FileNotFoundError, RuntimeError) as err:
        # Bad input: one clear line (what is wrong and how to fix it) instead of a traceback.
        print(f"lerobot-dcoda {verb}: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
