"""Console settings: theme, speed, camera panel and the keymap, from TOML files and the environment.

Files (all optional; missing ones are skipped):

- ``$LABCONSOLE_CONFIG`` or ``$XDG_CONFIG_HOME/labconsole/config.toml``
  (``~/.config/labconsole/config.toml``): the fields of :class:`ConsoleSettings`, and an
  optional ``[keymap]`` table.
- ``$LABCONSOLE_KEYMAP`` or ``.../labconsole/keymap.toml``: binding id -> keys, e.g.
  ``"approval.approve" = "y"`` (comma-separated for several keys). Overrides ``[keymap]``.

Environment variables win over files: ``LABCONSOLE_THEME``, ``LABCONSOLE_SPEED``.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from labconsole.runtime.pacing import parse_speed


class SettingsError(ValueError):
    """A settings file is unreadable or holds an invalid value (the message names the file)."""


class ConsoleSettings(BaseModel):
    """What a user may set for the console."""

    model_config = ConfigDict(extra="forbid")

    theme: str = "labevolver"
    """Textual theme name: ``labevolver`` (default), ``labevolver-light`` or any built-in theme."""

    speed: str = "max"
    """Lab seconds per wall second for console trials: ``max`` (no limit), ``1``, ``10x``, ``100x``..."""

    camera: bool = True
    """Show the camera panel on the run screen (toggle with ``c``)."""

    plot_refresh_s: float = Field(0.5, gt=0, le=5)
    """Redraw the pH/EC/balance plots at most this often (wall s): plotting is the costly part."""

    view_refresh_s: float = Field(0.25, ge=0, le=2)
    """Draw the trial's events at most this often (wall s; 0 draws each event as it comes)."""

    lab_process: bool = True
    """Run the lab in a child process (the UI keeps a core and the interpreter lock to itself);
    false runs it in a thread of the console's process."""

    keymap: dict[str, str] = Field(default_factory=dict)
    """Binding id -> keys (see docs/console.md for the ids)."""

    @field_validator("speed")
    @classmethod
    def _speed(cls, value: str) -> str:
        parse_speed(value)
        return value

    @property
    def speed_value(self) -> float | None:
        return parse_speed(self.speed)


def config_dir() -> Path:
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "labconsole"


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        return {}
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SettingsError(f"{path}: {exc}; fix or remove the file") from exc


def load_settings(env: dict[str, str] | None = None) -> ConsoleSettings:
    """Settings from the files and environment described in this module's docstring."""
    env = dict(os.environ if env is None else env)
    config_path = Path(env["LABCONSOLE_CONFIG"]) if env.get("LABCONSOLE_CONFIG") else config_dir() / "config.toml"
    keymap_path = Path(env["LABCONSOLE_KEYMAP"]) if env.get("LABCONSOLE_KEYMAP") else config_dir() / "keymap.toml"
    raw = _read_toml(config_path)
    keymap_file = _read_toml(keymap_path)
    keymap = {**raw.pop("keymap", {}), **keymap_file.get("keymap", keymap_file)}
    if env.get("LABCONSOLE_THEME"):
        raw["theme"] = env["LABCONSOLE_THEME"]
    if env.get("LABCONSOLE_SPEED"):
        raw["speed"] = env["LABCONSOLE_SPEED"]
    try:
        return ConsoleSettings(**raw, keymap={str(k): str(v) for k, v in keymap.items()})
    except ValueError as exc:
        raise SettingsError(f"console settings ({config_path}, {keymap_path}, environment): {exc}") from exc
