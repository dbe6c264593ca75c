"""Naming, loading and building onboard apps (`controllers.apps`).

A slot's value is one of:

* a built-in name (`controllers.builtin_apps`: ``fusion``, ``mpcm_pi``, ``stop``, ...);
* ``package.module:attr``: imported from the companion's Python path;
* a name an installed package registers in the ``swarmlink.onboard`` entry-point group
  (``[project.entry-points."swarmlink.onboard"] steer = "mypkg.ctl:Steer"``).

`resolve` turns a value into an `AppSpec` (the factory, its origin and the version of the
package it came from) or an `AppError` with one line; `check_scenario` resolves every
app of every vehicle and checks its parameters against the app's ``Params``, which is
what ``swarmlink check`` runs before anything is spawned. `build` makes the app for one
UAV. Parameters come from ``[onboard.params.<value>]`` and the vehicle's own
``[vehicle.onboard.params.<value>]`` (which wins key by key).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.metadata
import os
import re
import sys
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from comms.scenario import Scenario
from controllers.apps import SLOTS, App, AppContext, AppError
from controllers.builtin_apps import builtins

ENTRY_POINT_GROUP = "swarmlink.onboard"
_REFERENCE = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")
EXTRA = "app"  # the slot name of the extra apps (``[onboard] apps = [...]``)


@dataclass(frozen=True)
class AppSpec:
    slot: str
    name: str  # as the scenario writes it
    factory: Callable[[AppContext], App]
    origin: str  # "built-in", "module:attr", or the entry point's value
    package: str  # the distribution it came from ("swarmlink" for the built-ins)
    version: str
    params_type: type | None  # the app's declared Params dataclass, if any

    @property
    def builtin(self) -> bool:
        return self.origin == "built-in"

    def describe(self) -> str:
        return f"{self.name} = {self.origin} ({self.package} {self.version})"


@functools.cache
def _version(module_name: str) -> tuple[str, str]:
    """The distribution a module comes from and its version; cached, as the lookup reads
    every installed package's metadata (170 ms here), and each vehicle resolves its apps."""
    top = module_name.split(".", 1)[0]
    for dist in importlib.metadata.packages_distributions().get(top, []):
        try:
            return dist, importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    return top, "unversioned"


@functools.cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _import(slot: str, name: str, reference: str) -> Any:
    """``module:attr`` from the installed packages or the working directory (after them:
    as ``python -m`` finds a module of the folder it runs in, which is where the node
    processes look, without letting a local file shadow an installed package)."""
    module_name, _, attr = reference.partition(":")
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - any import failure is the app's, in one line
        raise AppError(f"{slot} app {name!r}: cannot import {module_name}: "
                       f"{type(exc).__name__}: {exc}") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise AppError(f"{slot} app {name!r}: {module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def resolve(slot: str, name: str) -> AppSpec:
    """The app a slot's value names, or an `AppError` saying why there is none."""
    table = builtins().get(slot, {})
    if name in table:
        return AppSpec(slot, name, table[name], "built-in", "swarmlink", _own_version(), None)
    if _REFERENCE.fullmatch(name):
        obj = _import(slot, name, name)
        origin, module_name = name, name.partition(":")[0]
    elif name in _entry_points():
        ep = _entry_points()[name]
        obj = _import(slot, name, ep.value)
        origin, module_name = ep.value, ep.value.partition(":")[0]
    else:
        known = ", ".join(table) if table else "none"
        raise AppError(f"{slot} app {name!r}: expected a built-in ({known}), a "
                       f"package.module:attr, or a name an installed package registers in "
                       f"{ENTRY_POINT_GROUP}, found none of these")
    if not callable(obj):
        raise AppError(f"{slot} app {name!r}: expected a class or factory taking an "
                       f"AppContext, found {type(obj).__name__}")
    if isinstance(obj, type) and not callable(getattr(obj, "step", None)):
        raise AppError(f"{slot} app {name!r}: expected a class with step(AppInput) -> "
                       f"AppOutput, found {obj.__name__} without step")
    params = getattr(obj, "Params", None)
    if params is not None and not dataclasses.is_dataclass(params):
        raise AppError(f"{slot} app {name!r}: expected Params to be a dataclass, found "
                       f"{type(params).__name__}")
    package, version = _version(module_name)
    return AppSpec(slot, name, obj, origin, package, version, params)


@functools.lru_cache(maxsize=1)
def _own_version() -> str:
    try:
        return importlib.metadata.version("swarmlink")
    except importlib.metadata.PackageNotFoundError:
        return "unversioned"


def params_of(spec: AppSpec, raw: Mapping[str, Any], where: str) -> Any:
    """The app's ``Params`` from ``raw`` (its declared fields and types), or an `AppError`
    naming the key; None for an app without ``Params`` (then ``raw`` must be empty)."""
    if spec.params_type is None:
        if raw:
            raise AppError(f"{where}: expected no parameters ({spec.name} declares no "
                           f"Params), found {', '.join(sorted(raw))}")
        return None
    fields = {f.name: f for f in dataclasses.fields(spec.params_type)}
    hints = typing.get_type_hints(spec.params_type)
    for key, value in raw.items():
        if key not in fields:
            raise AppError(f"{where}.{key}: expected one of {spec.name}'s parameters "
                           f"({', '.join(fields) or 'none'}), found {key!r}")
        kind = hints.get(key)
        ok = kind is None or kind is Any or (
            isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))
            if isinstance(kind, type) else True)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            raise AppError(f"{where}.{key}: expected {getattr(kind, '__name__', kind)}, found "
                           f"{type(value).__name__} {value!r}")
    try:
        return spec.params_type(**{k: float(v) if hints.get(k) is float else v
                                   for k, v in raw.items()})
    except Exception as exc:  # noqa: BLE001 - the app's own checks (__post_init__)
        raise AppError(f"{where}: {spec.name} refused its parameters: "
                       f"{type(exc).__name__}: {exc}") from None


@dataclass(frozen=True)
class Placed:
    """One app of one vehicle: its spec, where its parameters come from, and their value."""

    spec: AppSpec
    params: Any
    where: str


def apps_of(scn: Scenario, sysid: int) -> list[Placed]:
    """The apps of vehicle ``sysid`` in pipeline order (the four slots, then the extras);
    ``[[vehicle]] onboard`` overrides ``[onboard]`` slot by slot. An empty slot (``none``,
    or a formation slot without ``[cooperative]``) has no app."""
    onboard, vehicle = scn.onboard, scn.vehicle(sysid)
    chosen = dict(onboard.slots())
    chosen.update(dict(vehicle.onboard))
    out = []
    for slot in SLOTS:
        name = chosen[slot]
        if name == "none" or (slot == "formation" and not scn.cooperative.enabled
                              and name == "cooperative"):
            continue
        out.append(_placed(scn, sysid, slot, name))
    for name in onboard.apps + vehicle.apps:
        out.append(_placed(scn, sysid, EXTRA, name))
    return out


def _placed(scn: Scenario, sysid: int, slot: str, name: str) -> Placed:
    spec = resolve(slot, name)
    raw = {**scn.onboard.params_for(name), **scn.vehicle(sysid).params_for(name)}
    key = name if re.fullmatch(r"[\w-]+", name) else f'"{name}"'
    where = f"onboard.params.{key}"
    return Placed(spec, params_of(spec, raw, where), where)


def check_scenario(scn: Scenario) -> list[str]:
    """Every app of every vehicle resolved, its parameters checked, and each user's app
    built once for that vehicle (a constructor that raises is found here): the problems,
    one line each (``swarmlink check``'s, before anything is spawned)."""
    from comms import random_streams
    from controllers.apps import onboard_plan

    problems: list[str] = []
    plan = onboard_plan(scn)
    for sysid in scn.sysids:
        if scn.vehicle(sysid).external_companion:  # the user's program runs no apps
            continue
        plates = {i + 1: m.peer for i, m in enumerate(scn.vehicle(sysid).antennas)}
        try:
            for placed in apps_of(scn, sysid):
                if not placed.spec.builtin:
                    build(placed, AppContext(sysid, scn.run.dt_s, plan, placed.params,
                                             random_streams.app_stream(0, sysid, "check"),
                                             plates, placed.spec.name))
        except AppError as exc:
            line = f"vehicle {sysid}: {exc}"
            if str(exc) not in {p.split(": ", 1)[1] for p in problems}:
                problems.append(line)
    return problems


def build(placed: Placed, ctx: AppContext) -> App:
    """The app for one UAV, or an `AppError` naming it (a constructor that raised, or an
    object without ``step``)."""
    try:
        app = placed.spec.factory(ctx)
    except AppError:
        raise
    except Exception as exc:  # noqa: BLE001 - the app's own failure, in one line
        raise AppError(f"app {placed.spec.name}: its constructor raised "
                       f"{type(exc).__name__}: {exc}") from None
    if not callable(getattr(app, "step", None)):
        raise AppError(f"app {placed.spec.name}: expected an object with step(AppInput), "
                       f"found {type(app).__name__}")
    return app


def resolved_lines(scn: Scenario) -> list[str]:
    """What the resolved scenario records of its apps: per vehicle, each app's origin and
    the version of the package it came from (as comments: the file stays loadable)."""
    lines = []
    for sysid in scn.sysids:
        external = scn.vehicle(sysid).external_companion
        if external:
            lines.append(f"# vehicle {sysid} companion: external, {external}")
            continue
        for placed in apps_of(scn, sysid):
            lines.append(f"# vehicle {sysid} {placed.spec.slot}: {placed.spec.describe()}")
    return lines
