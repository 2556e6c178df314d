"""A cache of the command line's option tables, so ``--help`` and bad options answer at once.

Building ``tactile-rl explore``'s options imports the config dataclasses they are made from,
and with them torch, TorchRL and the finger's physics (seconds). The first time a subcommand
runs, its options (every ``argparse`` action: flags, types, choices, help, groups) are written
to the user's cache folder (:func:`tactile_rl.trainers.locations.cache_dir`) with the size and time
of
every project source file that building them read. Afterwards, while those files are
unchanged, the options are rebuilt from the cache without importing anything heavy: ``--help``
and argument errors come from it. A command line that parses is parsed again by the real
parser before it runs, so the cache can only make a message faster, never change what runs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from tactile_rl.trainers.cli_parser import CommandParser
from tactile_rl.trainers.config_cli import parse_bool
from tactile_rl.trainers.locations import cache_dir

VERSION = 1
TYPES: dict[str, Any] = {"int": int, "float": float, "str": str, "Path": Path,
                         "parse_bool": parse_bool}
"""The option types the cache can rebuild (an option of another type: not cached)."""
ACTIONS = {"_StoreAction": "store", "_StoreTrueAction": "store_true",
           "_StoreFalseAction": "store_false", "_AppendAction": "append", "_HelpAction": "help"}
PROJECT = Path(__file__).resolve().parents[1]
PACKAGES = ("trainers", "tactile_rl", "envs")


class NotCacheableError(Exception):
    """A parser with an option the cache cannot describe."""


def _plain(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value)


def _action(action: argparse.Action) -> dict[str, Any]:
    kind = ACTIONS.get(type(action).__name__)
    if kind is None:
        raise NotCacheableError(type(action).__name__)
    type_name = None
    if action.type is not None:
        type_name = getattr(action.type, "__name__", None)
        if type_name not in TYPES:
            raise NotCacheableError(f"type {action.type!r}")
    return {"kind": kind, "options": list(action.option_strings), "dest": action.dest,
            "nargs": action.nargs, "type": type_name, "default": _plain(action.default),
            "choices": _plain(action.choices), "required": action.required,
            "help": action.help, "metavar": _plain(action.metavar)}


def describe(parser: argparse.ArgumentParser) -> dict[str, Any]:
    """The parser as plain data: its groups with their options, and its sub-parsers."""
    groups = []
    sub: dict[str, Any] | None = None
    exclusive = parser._mutually_exclusive_groups
    exclusive_of = {id(action): i for i, group in enumerate(exclusive)
                    for action in group._group_actions}
    for group in parser._action_groups:  # argparse keeps no public list of them
        actions = []
        for action in group._group_actions:
            if isinstance(action, argparse._SubParsersAction):
                helps = {choice.dest: choice.help for choice in action._choices_actions}
                sub = {"dest": action.dest, "metavar": action.metavar,
                       "required": action.required,
                       "parsers": {name: {"help": helps.get(name), **describe(child)}
                                   for name, child in action.choices.items()}}
                continue
            actions.append({**_action(action), "exclusive": exclusive_of.get(id(action))})
        groups.append({"title": group.title, "description": group.description,
                       "actions": actions})
    return {"prog": parser.prog, "description": parser.description, "groups": groups,
            "exclusive": [{"required": group.required} for group in exclusive],
            "subparsers": sub}


def rebuild(spec: dict[str, Any], parser: argparse.ArgumentParser | None = None
            ) -> argparse.ArgumentParser:
    """A parser that parses, helps and errs as the described one."""
    if parser is None:
        parser = CommandParser(prog=spec["prog"], description=spec["description"],
                               add_help=False)
    known = {group.title: group for group in parser._action_groups}
    exclusive: dict[int, Any] = {}  # the mutually exclusive groups, made at their first member
    for group_spec in spec["groups"]:
        group = known.get(group_spec["title"])
        if group is None:
            group = parser.add_argument_group(group_spec["title"], group_spec["description"])
        for action in group_spec["actions"]:
            target = group
            if action.get("exclusive") is not None:
                index = action["exclusive"]
                if index not in exclusive:
                    exclusive[index] = group.add_mutually_exclusive_group(
                        required=spec["exclusive"][index]["required"])
                target = exclusive[index]
            kwargs: dict[str, Any] = {"dest": action["dest"], "help": action["help"],
                                      "action": action["kind"]}
            if action["kind"] == "help":
                kwargs.pop("dest")
            if action["kind"] in ("store", "append"):
                kwargs.update(nargs=action["nargs"], choices=action["choices"],
                              # argparse takes one metavar per value as a tuple
                              metavar=(tuple(action["metavar"])
                                       if isinstance(action["metavar"], list)
                                       else action["metavar"]),
                              default=action["default"],
                              type=TYPES[action["type"]] if action["type"] else None)
                if action["options"]:
                    kwargs["required"] = action["required"]
            if not action["options"]:  # a positional: its name is its dest
                kwargs.pop("dest")
                target.add_argument(action["dest"], **kwargs)
            else:
                target.add_argument(*action["options"], **kwargs)
    sub = spec["subparsers"]
    if sub is not None:
        subparsers = parser.add_subparsers(dest=sub["dest"], metavar=sub["metavar"],
                                           required=sub["required"])
        for name, child in sub["parsers"].items():
            rebuild(child, subparsers.add_parser(name, help=child["help"],
                                                 description=child["description"],
                                                 add_help=False))
    return parser


def _sources() -> dict[str, list[int]]:
    """Size and modification time of every project module loaded so far."""
    found = {}
    for module in list(sys.modules.values()):
        path = getattr(module, "__file__", None)
        if not path or not path.endswith(".py"):
            continue
        resolved = Path(path).resolve()
        if not (resolved.is_relative_to(PROJECT)
                and resolved.relative_to(PROJECT).parts[0] in PACKAGES):
            continue
        stat = resolved.stat()
        found[str(resolved)] = [stat.st_size, stat.st_mtime_ns]
    return found


def _fresh(sources: dict[str, list[int]]) -> bool:
    for path, (size, mtime) in sources.items():
        try:
            stat = os.stat(path)
        except OSError:
            return False
        if (stat.st_size, stat.st_mtime_ns) != (size, mtime):
            return False
    return True


def _path(key: str) -> Path:
    """One file per key and checkout (two checkouts keep their own tables)."""
    checkout = hashlib.sha1(str(PROJECT).encode()).hexdigest()[:10]
    return cache_dir() / "cli" / f"{key}-{checkout}-v{VERSION}.json"


def load(key: str) -> dict[str, Any] | None:
    """The cached description for ``key``, if its sources are unchanged."""
    try:
        entry = json.loads(_path(key).read_text())
    except (OSError, ValueError):
        return None
    if entry.get("project") != str(PROJECT) or not _fresh(entry.get("sources", {})):
        return None
    spec = entry.get("parser")
    return spec if isinstance(spec, dict) else None


def save(key: str, parser: argparse.ArgumentParser) -> None:
    """Cache ``parser`` under ``key`` (best effort: a cache that cannot be written is
    skipped, and a parser the cache cannot describe is not cached)."""
    try:
        entry = {"project": str(PROJECT), "sources": _sources(), "parser": describe(parser)}
    except NotCacheableError:
        return
    path = _path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(entry))
        os.replace(tmp, path)
    except OSError:
        return


def warm() -> list[str]:
    """Cache every subcommand's (and every figure's) option table now; returns the keys."""
    from tactile_rl.trainers.cli import SUBCOMMANDS, build_parser
    from tactile_rl.trainers.reproduce import FIGURES

    keys = []
    for argv in [[name] for name in SUBCOMMANDS if name != "reproduce"] + [
            ["reproduce", figure] for figure in FIGURES]:
        key = "-".join(argv)
        save(key, build_parser(argv))
        keys.append(key)
    return keys


if __name__ == "__main__":
    print(f"cached the options of {len(warm())} commands in {cache_dir() / 'cli'}")
