"""Typed reading of TOML tables that collects every error with its key path.

A `Reader` wraps one table; each typed call (``number``, ``integer``, ...)
checks one key and returns its value or the default. Errors are collected,
never raised one by one, so a user sees every mistake in a scenario at once. At
the end, ``finish`` reports the keys nobody asked for (unknown keys).

Defaults and bounds have one home, the frozen record a section is read into: a
Reader made with ``record=RunConfig`` takes a key's default from that dataclass
field (a field without a default makes the key required) and its physical
bounds from the field's metadata, written with `bounded`. A call may still pass
an explicit default or bounds (for keys that are not fields of the record).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

_MISSING = object()
FROM_RECORD: Any = object()  # "the record's default" (required where the field has none)


def bounded(default: Any = dataclasses.MISSING, minimum: float | None = None,
            maximum: float | None = None, *, exclusive_minimum: bool = False) -> Any:
    """A record field with its default and the range a scenario may give it."""
    meta = {"minimum": minimum, "maximum": maximum, "exclusive_minimum": exclusive_minimum}
    return dataclasses.field(default=default, metadata=meta)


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

    def __init__(self, table: Any, path: str, issues: Issues, record: type | None = None) -> None:
        self.path = path
        self.issues = issues
        self.used: set[str] = set()
        fields = dataclasses.fields(record) if record is not None else ()
        self._defaults = {f.name: f.default for f in fields
                          if f.default is not dataclasses.MISSING}
        self._bounds = {f.name: f.metadata for f in fields if "minimum" in f.metadata}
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

    def _default(self, key: str, default: Any) -> Any:
        return self._defaults.get(key, _MISSING) if default is FROM_RECORD else default

    def number(
        self,
        key: str,
        default: Any = FROM_RECORD,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
    ) -> float:
        default = self._default(key, default)
        if minimum is None and maximum is None and key in self._bounds:
            b = self._bounds[key]
            minimum, maximum, exclusive_minimum = b["minimum"], b["maximum"], \
                b["exclusive_minimum"]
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
            return default if default is not _MISSING else math.nan
        if maximum is not None and value > maximum:
            self.issues.add(path, f"a number <= {maximum:g}", describe(raw))
            return default if default is not _MISSING else math.nan
        return value

    def integer(
        self, key: str, default: Any = FROM_RECORD, *, minimum: int | None = None,
        maximum: int | None = None,
    ) -> int:
        default = self._default(key, default)
        if minimum is None and maximum is None and key in self._bounds:
            minimum, maximum = self._bounds[key]["minimum"], self._bounds[key]["maximum"]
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
            return default if default is not _MISSING else 0
        return raw

    def string(self, key: str, default: Any = FROM_RECORD, *,
               choices: Iterable[str] = ()) -> str:
        default = self._default(key, default)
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

    def boolean(self, key: str, default: Any = FROM_RECORD) -> bool:
        default = self._default(key, default)
        raw = self._raw(key, default)
        if raw is _MISSING:
            return bool(default) if default is not _MISSING else False
        if not isinstance(raw, bool):
            self.issues.add(join(self.path, key), "true or false", describe(raw))
            return bool(default) if default is not _MISSING else False
        return raw

    def table_of(self, key: str, required: bool = False, record: type | None = None) -> Reader:
        raw = self._raw(key, _MISSING if required else None)
        return Reader({} if raw is _MISSING or raw is None else raw, join(self.path, key),
                      self.issues, record)

    def array(self, key: str, default: Any = FROM_RECORD) -> list[Any]:
        default = self._default(key, default)
        raw = self._raw(key, default)
        if raw is _MISSING:
            return list(default) if default is not _MISSING else []
        if not isinstance(raw, list):
            self.issues.add(join(self.path, key), "an array", describe(raw))
            return []
        return raw

    def raw(self, key: str, default: Any = None) -> Any:
        """The value as it is (for keys whose type is a union the caller checks)."""
        value = self._raw(key, self._default(key, default))
        return default if value is _MISSING else value

    def check(self, ok: bool, key: str, expected: str, found: str) -> None:
        if not ok:
            self.issues.add(join(self.path, key) if key else self.path, expected, found)

    def finish(self) -> None:
        for key in sorted(set(self.table) - self.used):
            self.issues.add(join(self.path, key), "a known key", f"unknown key {key!r}")


def tables(reader: Reader, key: str, parse: Callable[[Reader], Any],
           required: bool = False, record: type | None = None) -> list[Any]:
    """Parse an array of tables (``[[key]]``) with ``parse``, one Reader per item
    (reading its defaults from ``record``)."""
    items = reader.array(key, _MISSING if required else [])
    out = []
    for i, item in enumerate(items):
        sub = Reader(item, join(join(reader.path, key), i), reader.issues, record)
        out.append(parse(sub))
        sub.finish()
    return out


REQUIRED: Any = _MISSING  # an explicit "no default": the key must be given
