"""MAVLink's units, in one place: every conversion between SI model values and wire fields.

Inside the models everything is SI in the ENU frame (`comms.angles` has the
frames); MAVLink carries integers in other units. Each function here is the
only place its conversion is written (`tests/unit/test_one_home.py` fails on a
second copy):

* times: ``time_usec`` microseconds (`usec`, `seconds`), ``time_boot_ms``
  milliseconds wrapped to 32 bits (`msec32`), message intervals (`interval_hz`);
* positions: degrees * 1e7 (`deg_e7`), millimetres (`mm`);
* velocities: centimetres per second (`cm_s`);
* headings: compass centidegrees in [0, 36000) (`compass_cdeg`);
* parameter names: a NUL-padded ``param_id`` as text (`param_text`).

Rounding is to the nearest integer (ties to even, Python's ``round``).
"""

from __future__ import annotations

from comms.angles import enu_rad_to_compass_deg


def usec(t_s: float) -> int:
    """Seconds to a MAVLink ``time_usec`` (microseconds)."""
    return int(round(t_s * 1e6))


def nsec(t_s: float) -> int:
    """Seconds to MAVLink's nanoseconds (TIMESYNC's ts1, the external companion's tick)."""
    return int(round(t_s * 1e9))


def seconds(time_usec: int) -> float:
    """A MAVLink ``time_usec`` (microseconds) to seconds."""
    return time_usec * 1e-6


def msec32(t_s: float) -> int:
    """Seconds to a MAVLink ``time_boot_ms``: milliseconds, wrapped to 32 bits."""
    return int(round(t_s * 1000.0)) & 0xFFFFFFFF


def interval_hz(interval_us: float) -> float:
    """A MESSAGE_INTERVAL's ``interval_us`` (microseconds between messages) to a rate."""
    return 1e6 / interval_us


def deg_e7(deg: float) -> int:
    """Degrees of latitude or longitude to MAVLink's degrees * 1e7."""
    return int(round(deg * 1e7))


def mm(m: float) -> int:
    """Metres to millimetres (altitudes, accuracies)."""
    return int(round(m * 1000.0))


def cm_s(mps: float) -> int:
    """Metres per second to centimetres per second."""
    return int(round(mps * 100.0))


def compass_cdeg(heading_enu_rad: float) -> int:
    """An ENU heading (rad from East, CCW) to compass centidegrees (clockwise from North)."""
    return int(round(enu_rad_to_compass_deg(heading_enu_rad) * 100.0)) % 36000


def param_text(raw) -> str:
    """A ``param_id`` as text (pymavlink gives str or bytes, NUL-padded to 16)."""
    text = raw if isinstance(raw, str) else raw.decode(errors="replace")
    return text.split("\x00", 1)[0]
