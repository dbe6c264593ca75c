"""A vehicle whose velocity is a state, as the scenario declares it (docs/models.md 9.4):
``[[vehicle]] dynamics = { drag = { model = "switching", pdf = ..., mean_hold_s = ... } }``
and the pdfs of random parameters (also the game files'). The records, then their readers
(a `comms.scenario.schema.Reader` each, every problem an issue with its path)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from comms.scenario.schema import Reader, bounded, describe, join

PDF_KINDS = ("uniform", "normal", "exponential")
RANDOM_PARAMETER_MODELS = ("constant", "switching")


@dataclass(frozen=True)
class Pdf:
    """A parameter's density, ``{ uniform = [low, high] }``, ``{ normal = [mean, std] }`` or
    ``{ exponential = rate }``: what the swarm's truth draws from and what the onboard
    game learner takes its MPCM points of."""

    kind: str = "uniform"
    values: tuple[float, ...] = (0.0, 1.0)

    @property
    def mean(self) -> float:
        if self.kind == "exponential":
            return 1.0 / self.values[0]
        return (self.values[0] + self.values[1]) / 2.0 if self.kind == "uniform" \
            else self.values[0]

    def to_toml(self) -> dict[str, Any]:
        return {self.kind: self.values[0] if self.kind == "exponential" else list(self.values)}


@dataclass(frozen=True)
class RandomParameter:
    """A vehicle parameter that is constant or switches at random: at each step it is
    redrawn from ``pdf`` with probability 1 - exp(-dt / mean_hold_s) (docs/models.md 9)."""

    model: str = "constant"
    value: float = bounded(0.0, 0.0, 100.0)  # constant
    pdf: Pdf | None = None  # switching
    mean_hold_s: float = bounded(5.0, 0.0, 1e6, exclusive_minimum=True)  # switching

    def to_toml(self) -> dict[str, Any]:
        if self.model == "constant":
            return {"model": "constant", "value": self.value}
        return {"model": "switching", "pdf": self.pdf.to_toml(),
                "mean_hold_s": self.mean_hold_s}


@dataclass(frozen=True)
class Dynamics:
    """``[[vehicle]] dynamics = { drag = {...} }``: the vehicle's velocity is a state,
    v' = -K(t) v + a, with a the commanded acceleration (an acceleration setpoint, or the
    autopilot's velocity hold: a = K_nominal v_target + (v_target - v) / track_s), |a| at
    most accel_max_mps2. No drag (the default): the kinematic vehicle of section 1."""

    drag: RandomParameter | None = None
    accel_max_mps2: float = bounded(5.0, 0.0, 100.0, exclusive_minimum=True)
    track_s: float = bounded(1.0, 0.0, 60.0, exclusive_minimum=True)

    @property
    def enabled(self) -> bool:
        return self.drag is not None

    @property
    def nominal_drag(self) -> float:
        """What the autopilot assumes: the constant, or the pdf's mean."""
        d = self.drag
        return 0.0 if d is None else (d.value if d.model == "constant" else d.pdf.mean)

    def to_toml(self) -> dict[str, Any]:
        return {"drag": self.drag.to_toml(), "accel_max_mps2": self.accel_max_mps2,
                "track_s": self.track_s}


def pdf(r: Reader, key: str) -> Pdf | None:
    """``key = { uniform = [low, high] }`` (low < high), ``{ normal = [mean, std] }``
    (std > 0) or ``{ exponential = rate }`` (rate > 0); None (and an issue) if wrong."""
    t = r.table_of(key)
    where = t.path
    given = [k for k in PDF_KINDS if k in t.table]
    if len(given) != 1:
        r.issues.add(where, "one of { uniform = [low, high] }, { normal = [mean, std] } or "
                     "{ exponential = rate }", describe(t.table))
        t.used.update(t.table)
        return None
    kind = given[0]
    raw = t.raw(kind)
    values = raw if isinstance(raw, list) else [raw]
    want = 1 if kind == "exponential" else 2
    ok = len(values) == want and all(isinstance(v, int | float) and not isinstance(v, bool)
                                     and math.isfinite(v) for v in values)
    if ok and kind == "uniform":
        ok = values[0] < values[1]
    elif ok:
        ok = values[-1] > 0
    if not ok:
        expected = {"uniform": "[low, high] with low < high", "normal": "[mean, std] with "
                    "std > 0", "exponential": "a rate > 0"}[kind]
        r.issues.add(join(where, kind), expected, describe(raw))
        t.finish()
        return None
    t.finish()
    return Pdf(kind, tuple(float(v) for v in values))


def random_parameter(r: Reader, key: str, lowest: float) -> RandomParameter | None:
    """``key = { model = "constant", value = ... }`` or ``{ model = "switching", pdf = ...,
    mean_hold_s = ... }``; ``lowest``: the smallest value the parameter may take (a
    normal pdf must put it 4 standard deviations below the mean)."""
    if key not in r.table:
        r.used.add(key)
        return None
    t = r.table_of(key, record=RandomParameter)
    model = t.string("model", choices=RANDOM_PARAMETER_MODELS)
    if model == "switching":
        density = pdf(t, "pdf")
        if density is None and "pdf" not in t.table:
            t.issues.add(join(t.path, "pdf"), "a value (required for model = \"switching\")",
                         "nothing")
        if density is not None:
            low = {"uniform": density.values[0], "exponential": 0.0,
                   "normal": density.values[0] - 4 * density.values[-1]}[density.kind]
            t.check(low >= lowest, "pdf", f"values >= {lowest:g} (a normal pdf: mean - 4 std)",
                    str(density.to_toml()))
        p = RandomParameter("switching", pdf=density, mean_hold_s=t.number("mean_hold_s"))
    else:
        p = RandomParameter("constant", value=t.number("value"))
    t.finish()
    return p


def dynamics(r: Reader) -> Dynamics:
    d = Dynamics(drag=random_parameter(r, "drag", 0.0),
                 accel_max_mps2=r.number("accel_max_mps2"), track_s=r.number("track_s"))
    if r.table and d.drag is None:
        r.issues.add(join(r.path, "drag"), "a value (the dynamics' drag K, 1/s)", "nothing")
    return d
