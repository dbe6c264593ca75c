"""Finding and reading scenario files: a path, or the name of a built-in beside this module."""

from __future__ import annotations

import stat
import tomllib
from pathlib import Path
from typing import Any

from comms.scenario.errors import ScenarioError
from comms.scenario.overrides import apply_override
from comms.scenario.parse import parse_scenario
from comms.scenario.records import Scenario

MAX_FILE_BYTES = 16 * 1024 * 1024  # a scenario is text a person wrote


def builtin_dir() -> Path:
    """The built-in scenarios: ordinary files shipped inside this package."""
    return Path(__file__).resolve().parent / "builtins"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.toml"))


def exists(path: Path) -> bool:
    """``path.exists()`` that is False, not an OSError, for a name the system cannot look up
    (a component over 255 bytes: ENAMETOOLONG)."""
    try:
        return path.exists()
    except OSError:
        return False


def resolve_path(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or exists(path) or "/" in name_or_path:
        return path
    candidate = builtin_dir() / f"{name_or_path}.toml"
    if exists(candidate):
        return candidate
    raise ScenarioError([f"{name_or_path}: expected a TOML file or a built-in scenario "
                         f"({', '.join(builtin_names())}), found neither"])


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def read_raw(path: Path) -> dict[str, Any]:
    """The decoded TOML of a regular file; never blocks on a FIFO or a device."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ScenarioError([f"{path}: expected a readable TOML file, found no such file"]) \
            from None
    except OSError as exc:
        raise ScenarioError([f"{path}: expected a readable TOML file, found {exc.strerror}"]) \
            from None
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError([f"{path}: expected a TOML file, found {_kind(st.st_mode)}"])
    if st.st_size > MAX_FILE_BYTES:
        raise ScenarioError([f"{path}: expected a TOML file of at most {MAX_FILE_BYTES} bytes, "
                             f"found {st.st_size} bytes"])
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError([f"{path}: expected a readable TOML file, found {exc.strerror}"]) \
            from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError([f"{path}: expected UTF-8 text (TOML), found a byte 0x"
                             f"{data[exc.start]:02x} that is not UTF-8 at offset {exc.start}"]) \
            from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"{path}: expected valid TOML, found a syntax error: {exc}"]) \
            from None


def load_scenario(name_or_path: str, overrides: tuple[str, ...] = (),
                  seed: int | None = None) -> Scenario:
    """Read, override and validate a scenario; raises `ScenarioError` listing every problem."""
    path = resolve_path(name_or_path)
    raw = read_raw(path)
    errors = []
    for assignment in overrides:
        try:
            apply_override(raw, assignment)
        except ScenarioError as exc:
            errors.extend(exc.errors)
    if seed is not None:
        raw.setdefault("run", {})
        if isinstance(raw["run"], dict):
            raw["run"]["seed"] = seed
    try:
        scenario = parse_scenario(raw, str(path), default_name=path.stem)
    except ScenarioError as exc:
        errors.extend(exc.errors)
        raise ScenarioError(errors) from None
    if errors:
        raise ScenarioError(errors)
    return scenario
