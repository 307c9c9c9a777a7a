"""The Fly screen's keys, without Textual: one binding id and default key per command, and
the operator's own keys from the keymap file in the per-user config folder (platformdirs:
`~/.config/eepp-gcs/keymap.toml` on Linux):

    [keymap]
    "fly.arm" = "ctrl+a"      # one key, or several separated by commas: "f5,ctrl+r"
    "fly.return" = "f8"

`load_keymap` never raises: a file that cannot be read, is not TOML, or names an id or a
key that does not exist gives one message per problem (the file and the line) and the
defaults are used entirely, so a typo never leaves a command on a half-changed key.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple


class Command(NamedTuple):
    key: str  # the default
    action: str  # the screen's action
    description: str  # the footer's label


# The Fly screen's commands in footer order; the ids are what keymap.toml names.
FLY_COMMANDS: dict[str, Command] = {
    "fly.connect": Command("c", "connect", "Connect"),
    "fly.upload": Command("u", "vehicle('upload')", "Upload"),
    "fly.arm": Command("a", "vehicle('arm')", "Arm"),
    "fly.start": Command("s", "vehicle('start')", "Start"),
    "fly.hold": Command("h", "vehicle('hold')", "Hold"),
    "fly.resume": Command("r", "vehicle('resume')", "Resume"),
    # the default return is the priced way home (FlightDriver.home: re-planned, uploaded,
    # the vehicle's RTL only as its fallback); the vehicle's own RTL keeps its name
    "fly.return": Command("t", "vehicle('home')", "Home"),
    "fly.rtl": Command("T", "vehicle('rtl')", "RTL"),
    "fly.land": Command("l", "vehicle('land')", "Land"),
}
# Textual's key names: "a", "A", "f8", "ctrl+a", "shift+f5", "question_mark", "space"...
KEY_NAME = re.compile(r"[A-Za-z0-9_]+(\+[A-Za-z0-9_]+)*")


def keymap_path() -> Path:
    from platformdirs import user_config_dir

    return Path(user_config_dir("eepp-gcs", appauthor=False)) / "keymap.toml"


@dataclass
class Keymap:
    path: Path
    keys: dict[str, str] = field(default_factory=dict)  # id -> keys, only those changed
    problems: list[str] = field(default_factory=list)  # "<file>:<line>: what is wrong"


def _line_of(text: str, name: str) -> int | None:
    """The line that sets `name`, or opens it as a table (TOML keeps no positions)."""
    quoted = re.escape(name)
    pattern = re.compile(rf"^[ \t]*(\[[ \t]*)?(\"{quoted}\"|'{quoted}'|{quoted})[ \t]*[=\]]",
                         re.MULTILINE)
    found = pattern.search(text)
    return None if found is None else text.count("\n", 0, found.start()) + 1


def _flat(table: dict[str, object], prefix: str = "") -> dict[str, object]:
    """`fly.arm = "x"` unquoted is TOML for {"fly": {"arm": "x"}}: the same id as "fly.arm"."""
    out: dict[str, object] = {}
    for name, value in table.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = value
    return out


def load_keymap(path: Path | None = None, commands: dict[str, Command] = FLY_COMMANDS,
                reserved: frozenset[str] = frozenset()) -> Keymap:
    """The operator's keys from `path` (default: `keymap_path()`); no file: the defaults.
    A key given to two commands, or one of `reserved` (the app's own keys), is a problem:
    Textual would quietly take it from the other command."""
    path = keymap_path() if path is None else path
    result = Keymap(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return result
    except (OSError, UnicodeDecodeError) as exc:
        result.problems.append(f"{path}: cannot be read ({exc})")
        return result
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends "(at line L, column C)"
        result.problems.append(f"{path}: not TOML: {exc}")
        return result

    def at(name: str) -> str:
        line = _line_of(text, name)
        return f"{path}:{line}" if line is not None else str(path)

    for name in data:
        if name != "keymap":
            result.problems.append(f"{at(name)}: unknown table or key {name!r} "
                                   "(the file holds one [keymap] table)")
    table = data.get("keymap", {})
    if not isinstance(table, dict):
        result.problems.append(f"{at('keymap')}: keymap must be a table: [keymap]")
        table = {}
    for binding_id, keys in _flat(table).items():
        if binding_id not in commands:
            result.problems.append(f"{at(binding_id)}: unknown command id {binding_id!r} "
                                   f"(known: {', '.join(commands)})")
        elif not isinstance(keys, str) or not all(
                KEY_NAME.fullmatch(k.strip()) for k in keys.split(",")):
            result.problems.append(f"{at(binding_id)}: {binding_id} = {keys!r} is not a key "
                                   "(e.g. \"a\", \"f8\", \"ctrl+a\"; several: \"f8,ctrl+r\")")
        else:
            result.keys[binding_id] = ",".join(k.strip() for k in keys.split(","))
    _clashes(result, commands, reserved, at)
    if result.problems:
        result.keys = {}  # the defaults, all of them
    return result


def _clashes(result: Keymap, commands: dict[str, Command], reserved: frozenset[str],
             at: Callable[[str], str]) -> None:
    owner: dict[str, str] = {}  # key -> the command that has it after the remapping
    for binding_id, cmd in commands.items():
        for key in result.keys.get(binding_id, cmd.key).split(","):
            if key in reserved:
                result.problems.append(f"{at(binding_id)}: {binding_id} = {key!r} is the "
                                       "app's own key")
            elif key in owner:
                first, second = sorted((owner[key], binding_id),
                                       key=lambda i: i not in result.keys)  # the remapped one
                result.problems.append(f"{at(first)}: {first} = {key!r} is also {second}'s "
                                       "key (give that one another key too)")
            else:
                owner[key] = binding_id


__all__ = ["FLY_COMMANDS", "Command", "Keymap", "keymap_path", "load_keymap"]
