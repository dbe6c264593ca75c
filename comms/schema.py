"""Typed reading of TOML tables that collects every error with its key path.

A `Reader` wraps one table; each ``take`` call checks one key and returns its
value or the default. Errors are collected, never raised one by one, so a user
sees every mistake in a scenario at once. At the end, ``finish`` reports the
keys nobody asked for (unknown keys).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

_MISSING = object()


@dataclass(frozen=True)
class SchemaIssue:
    path: str
    expected: str
    found: str

    def format(self, source: str) -> str:
        return f"{source}: {self.path}: expected {self.expected}, found {self.found}"


def describe(value: Any) -> str:
    """Short, user-facing description of a found value (type and value)."""
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int | float):
        return f"number {value!r}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, dict):
        return f"table with keys {sorted(value)}"
    if isinstance(value, list):
        return f"array of {len(value)} items"
    return f"{type(value).__name__} {value!r}"


class Issues:
    """The list of problems found while reading one scenario."""

    def __init__(self) -> None:
        self.items: list[SchemaIssue] = []

    def add(self, path: str, expected: str, found: str) -> None:
        self.items.append(SchemaIssue(path, expected, found))

    def __bool__(self) -> bool:
        return bool(self.items)


def join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


class Reader:
    """Reads one TOML table at ``path``; problems go to ``issues``."""

    def __init__(self, table: Any, path: str, issues: Issues) -> None:
        self.path = path
        self.issues = issues
        self.used: set[str] = set()
        if isinstance(table, dict):
            self.table = table
        else:
            issues.add(path, "a table", describe(table))
            self.table = {}

    def _raw(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key in self.table:
            return self.table[key]
        if default is _MISSING:
            self.issues.add(join(self.path, key), "a value (required)", "nothing")
        return _MISSING

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
    ) -> float:
        raw = self._raw(key, default)
        if raw is _MISSING:
            return default if default is not _MISSING else math.nan
        path = join(self.path, key)
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
            self.issues.add(path, "a finite number", describe(raw))
            return default if default is not _MISSING else math.nan
        value = float(raw)
        if minimum is not None and (value < minimum or (exclusive_minimum and value == minimum)):
            relation = ">" if exclusive_minimum else ">="
            self.issues.add(path, f"a number {relation} {minimum:g}", describe(raw))
        if maximum is not None and value > maximum:
            self.issues.add(path, f"a number <= {maximum:g}", describe(raw))
        return value

    def integer(
        self, key: str, default: Any = _MISSING, *, minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        raw = self._raw(key, default)
        if raw is _MISSING:
            return default if default is not _MISSING else 0
        path = join(self.path, key)
        if isinstance(raw, bool) or not isinstance(raw, int):
            self.issues.add(path, "an integer", describe(raw))
            return default if default is not _MISSING else 0
        if (minimum is not None and raw < minimum) or (maximum is not None and raw > maximum):
            lo = "-inf" if minimum is None else str(minimum)
            hi = "inf" if maximum is None else str(maximum)
            self.issues.add(path, f"an integer in [{lo}, {hi}]", describe(raw))
        return raw

    def string(self, key: str, default: Any = _MISSING, *, choices: Iterable[str] = ()) -> str:
        raw = self._raw(key, default)
        if raw is _MISSING:
            return default if default is not _MISSING else ""
        path = join(self.path, key)
        options = tuple(choices)
        if not isinstance(raw, str):
            self.issues.add(path, "a string", describe(raw))
            return default if default is not _MISSING else ""
        if options and raw not in options:
            self.issues.add(path, "one of " + ", ".join(repr(c) for c in options), describe(raw))
        return raw

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        raw = self._raw(key, default)
        if raw is _MISSING:
            return bool(default) if default is not _MISSING else False
        if not isinstance(raw, bool):
            self.issues.add(join(self.path, key), "true or false", describe(raw))
            return bool(default) if default is not _MISSING else False
        return raw

    def table_of(self, key: str, required: bool = False) -> Reader:
        raw = self._raw(key, _MISSING if required else None)
        return Reader({} if raw is _MISSING or raw is None else raw, join(self.path, key),
                      self.issues)

    def array(self, key: str, default: Any = _MISSING) -> list[Any]:
        raw = self._raw(key, default)
        if raw is _MISSING:
            return list(default) if default is not _MISSING else []
        if not isinstance(raw, list):
            self.issues.add(join(self.path, key), "an array", describe(raw))
            return []
        return raw

    def raw(self, key: str, default: Any = None) -> Any:
        """The value as it is (for keys whose type is a union the caller checks)."""
        value = self._raw(key, default)
        return default if value is _MISSING else value

    def check(self, ok: bool, key: str, expected: str, found: str) -> None:
        if not ok:
            self.issues.add(join(self.path, key) if key else self.path, expected, found)

    def finish(self) -> None:
        for key in sorted(set(self.table) - self.used):
            self.issues.add(join(self.path, key), "a known key", f"unknown key {key!r}")


def tables(reader: Reader, key: str, parse: Callable[[Reader], Any],
           required: bool = False) -> list[Any]:
    """Parse an array of tables (``[[key]]``) with ``parse``, one Reader per item."""
    items = reader.array(key, _MISSING if required else [])
    out = []
    for i, item in enumerate(items):
        sub = Reader(item, join(join(reader.path, key), i), reader.issues)
        out.append(parse(sub))
        sub.finish()
    return out
