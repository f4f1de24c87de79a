"""Accept both flag spellings: the design card's ``--repo-id X`` and LeRobot's ``--repo_id=X``.

draccus only knows ``--field_name=value`` / ``--field_name value`` with underscores, and
needs an explicit value for booleans. This rewrites dashed names to underscores and a bare
boolean flag (``--overwrite``) to ``--overwrite=true`` before draccus sees the arguments.
"""

from __future__ import annotations

import dataclasses
import typing

import draccus


def _bool_fields(cls: type) -> set[str]:
    hints = typing.get_type_hints(cls)
    return {f.name for f in dataclasses.fields(cls) if hints.get(f.name) is bool}


def _list_fields(cls: type) -> set[str]:
    hints = typing.get_type_hints(cls)
    return {f.name for f in dataclasses.fields(cls) if "list" in str(hints.get(f.name, "")).lower()}


def normalize_args(cls: type, argv: list[str]) -> list[str]:
    bools = _bool_fields(cls)
    lists = _list_fields(cls)
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg.startswith("--") and len(arg) > 2:
            name, eq, value = arg[2:].partition("=")
            name = name.replace("-", "_")
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            if not eq and name in lists and nxt is not None and not nxt.startswith("--") and not nxt.startswith("["):
                # shell-style lists (`--repo-ids A B C`) -> draccus' `--repo_ids=[A,B,C]`
                values = []
                while i + 1 < len(argv) and not argv[i + 1].startswith("--"):
                    values.append(argv[i + 1])
                    i += 1
                out.append(f"--{name}=[{','.join(values)}]")
            elif not eq and name in bools and (nxt is None or nxt.startswith("--")):
                out.append(f"--{name}=true")
            elif not eq and name.startswith("no_") and name[3:] in bools:
                out.append(f"--{name[3:]}=false")
            else:
                out.append(f"--{name}" + (f"={value}" if eq else ""))
        else:
            out.append(arg)
        i += 1
    return out


def parse[T](cls: type[T], argv: list[str], prog: str) -> T:
    """Parse ``argv`` into ``cls``; ``--config_path FILE`` (YAML/JSON) provides defaults."""
    args = normalize_args(cls, argv)
    config_path = None
    rest: list[str] = []
    i = 0
    while i < len(args):
        if args[i].startswith("--config_path"):
            if "=" in args[i]:
                config_path = args[i].split("=", 1)[1]
            else:
                config_path = args[i + 1]
                i += 1
        else:
            rest.append(args[i])
        i += 1
    return draccus.parse(config_class=cls, config_path=config_path, args=rest, prog=prog)
