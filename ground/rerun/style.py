"""What a swarmlink recording looks like: colours, the event lines, the default blueprint.

Pure helpers of the Rerun recorder (`ground.rerun.node`); the screenshot test and
`swarmlink view` use them too. Colours: one per UAV (by sysid, cycling) for its marker,
trail, beam and the estimates it makes, red while its GPS is denied; links from red at
the receiver sensitivity to green 40 dB above it, grey when down.
"""

from __future__ import annotations

import math

import numpy as np

from comms.scenario import Scenario

GPS_DENIED = (255, 60, 60)  # a UAV's marker while its GPS is denied
#: one colour per UAV (by sysid, cycling) for its marker, trail, beam and the estimates it
#: makes; none of them is GPS_DENIED's red or the links' red-to-green
PALETTE = ((40, 120, 255), (255, 160, 30), (190, 80, 255), (0, 200, 200),
           (255, 90, 200), (255, 255, 255), (120, 200, 255), (120, 255, 160))


def event_line(event: dict) -> str:
    """``35.0 s  gps_denied  UAV 1``: time, kind, who, then the other fields as key=value."""
    rest = {k: v for k, v in event.items() if k not in ("t_s", "kind")}
    who = f"UAV {rest.pop('sysid')}" if "sysid" in rest else \
        f"link {rest.pop('link')}" if "link" in rest else ""
    extra = "  ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in sorted(rest.items()))
    return "  ".join(x for x in (f"{event.get('t_s', 0.0):.1f} s", str(event.get("kind")),
                                 who, extra) if x)


def uav_colour(sysid: int) -> tuple[int, int, int]:
    return PALETTE[(sysid - 1) % len(PALETTE)]


def break_at_wraps(points: np.ndarray, box_m: float | None) -> list[np.ndarray]:
    """A trail as strips that end where the position wrapped around the torus box (a jump
    of more than half the box), so no line crosses the box; open airspace: one strip."""
    if box_m is None or len(points) < 2:
        return [points]
    jumps = np.flatnonzero(np.abs(np.diff(points[:, :2], axis=0)).max(axis=1) > box_m / 2.0)
    return [seg for seg in np.split(points, jumps + 1) if len(seg) > 1]
UAV_MARKER_UI = -6.0  # a negative radius is in UI points: visible at any zoom
ESTIMATE_MARKER_UI = -3.0
GROUP_LINKS_ABOVE = 6  # more links than this: the link plots split by receiving UAV
COLOUR_NAMES = ("blue", "orange", "purple", "teal", "pink", "white", "light blue",
                "light green")  # PALETTE's, for the legend
FORMATION_EDGE_UI = -2.5  # the live graph's arrows: thicker than the antenna boresights
LINK_DOWN = (150, 150, 150, 160)  # a pair whose links are both below the sensitivity


def rssi_colours(rssi_dbm: np.ndarray, sensitivity_dbm: float) -> np.ndarray:
    """Red at the sensitivity, green 40 dB above it (RGBA uint8, one row per link)."""
    f = np.clip((rssi_dbm - sensitivity_dbm) / 40.0, 0.0, 1.0)
    rgba = np.zeros((len(f), 4), dtype=np.uint8)
    rgba[:, 0] = (255 * (1 - f)).astype(np.uint8)
    rgba[:, 1] = (255 * f).astype(np.uint8)
    rgba[:, 2] = 40
    rgba[:, 3] = 255
    return rgba


FRAME_S = 30.0  # the swarm view frames where the UAVs can be in the first 30 s


def top_down_eye(scn: Scenario) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Where the swarm view's camera starts: above the middle of the launch positions (or
    of the torus box), high enough to frame them and how far the fastest can fly in
    FRAME_S; looking straight down, north up. With a formation: above its leader, framing
    the formation (the blueprint makes the eye follow the leader)."""
    airspace = scn.world.airspace
    coop = scn.cooperative
    if coop.enabled:  # the formation around the leader, which the eye follows
        lead = scn.vehicle(coop.leader).start
        xs = [lead.x_m] + [lead.x_m + f.offset.x_m for f in coop.followers]
        ys = [lead.y_m] + [lead.y_m + f.offset.y_m for f in coop.followers]
        cx, cy = lead.x_m, lead.y_m
        half = max(max(abs(x - cx) for x in xs), max(abs(y - cy) for y in ys)) + 30.0
    elif airspace.kind == "torus":
        half = airspace.size_m / 2.0
        cx = cy = half
    else:
        xs = [v.start.x_m for v in scn.vehicles]
        ys = [v.start.y_m for v in scn.vehicles]
        cx, cy = (min(xs) + max(xs)) / 2.0, (min(ys) + max(ys)) / 2.0
        fastest = max(v.mobility.speed_max_mps if v.mobility.model == "smooth_turn"
                      else v.mobility.speed_mps if v.mobility.model == "random_direction"
                      else 0.0 for v in scn.vehicles)
        half = max(max(xs) - min(xs), max(ys) - min(ys)) / 2.0 + fastest * FRAME_S
    z = float(np.mean([v.start.alt_m for v in scn.vehicles]))
    height = 2.4 * max(half, 50.0)  # the default field of view, with a margin
    return (cx, cy - 1e-3 * height, z + height), (cx, cy, z)


def beam_fan(p: tuple, heading: float, offsets: np.ndarray, range_m: float) -> np.ndarray:
    """A beam's outline: apex, the arc of ``heading + offsets`` at ``range_m``, the apex."""
    arc = heading + offsets
    fan = np.empty((len(arc) + 2, 3))
    fan[:] = p
    fan[1:-1, 0] += range_m * np.cos(arc)
    fan[1:-1, 1] += range_m * np.sin(arc)
    return fan


def sigma_ellipse(x: float, y: float, z: float, cxx: float, cxy: float, cyy: float,
                  unit_circle: np.ndarray, k: float = 2.0) -> np.ndarray:
    """A 2-D covariance's k-sigma ellipse, {d : d^T C^-1 d = k^2} around (x, y), as a ring
    (M, 3) at height z: (x, y) + k L u for the points u of ``unit_circle`` (2, M), L the
    Cholesky factor of C (L L^T = C maps the unit circle onto it). Closed form: a 2 x 2
    needs no LAPACK call. A C that is not positive definite is clipped (sqrt of max(0, .))."""
    l11 = math.sqrt(max(cxx, 0.0))
    l21 = cxy / l11 if l11 > 0.0 else 0.0
    l22 = math.sqrt(max(cyy - l21 * l21, 0.0))
    cos, sin = unit_circle
    ring = np.empty((cos.shape[0], 3))
    ring[:, 0] = x + (k * l11) * cos
    ring[:, 1] = y + (k * l21) * cos + (k * l22) * sin
    ring[:, 2] = z
    return ring


def link_groups(links: tuple[tuple[int, int], ...]) -> dict[str, list[int]]:
    """Entity path suffix -> indices of the links plotted together: all in one plot up to
    GROUP_LINKS_ABOVE links, else one group per receiving UAV (``/uav_<rx>``)."""
    if len(links) <= GROUP_LINKS_ABOVE:
        return {"": list(range(len(links)))}
    out: dict[str, list[int]] = {}
    for k, (_tx, rx) in enumerate(links):
        out.setdefault(f"/uav_{rx}", []).append(k)
    return out


def legend(scn: Scenario) -> str:
    """The recording's legend (markdown): UAV colours, the link scale, GPS denial."""
    s = scn.radio.sensitivity_dbm
    uavs = ", ".join(f"UAV {v.sysid} {COLOUR_NAMES[(v.sysid - 1) % len(PALETTE)]}"
                     for v in scn.vehicles)
    lines = [
        "**UAVs** (marker, trail, beam and the estimates it makes): " + uavs + ".",
        "A UAV's marker turns **red** while its GPS is denied.",
        f"**Links** (`world/links`), the better direction's RSSI: red at the sensitivity "
        f"({s:g} dBm), through olive at +20 dB ({s + 20:g} dBm), to green at +40 dB "
        f"({s + 40:g} dBm) and above; grey when both directions are below the sensitivity.",
        "Arrows: antenna boresights (`to <peer>`); fans: the main lobe to its first nulls.",
    ]
    if scn.cooperative.enabled:
        lines.append("**Formation** (`world/formation`): the live graph's edges j -> i, in "
                     "the colour of j (the UAV whose state is received).")
    return "\n\n".join(lines)


def _link_view(rrb, scn: Scenario, kind: str, name: str):
    """One link plot, or with many links a tab per receiving UAV."""
    groups = link_groups(scn.links())
    if list(groups) == [""]:
        return rrb.TimeSeriesView(origin=f"plots/links/{kind}", name=name)
    return rrb.Tabs(*(rrb.TimeSeriesView(origin=f"plots/links/{kind}{suffix}",
                                         name=f"{name}: to UAV {suffix.split('_')[1]}")
                      for suffix in groups), name=name)


def blueprint(rrb, scn: Scenario):
    position, target = top_down_eye(scn)
    coop = scn.cooperative
    # a formation is small against how far it flies: the eye follows the leader
    follow = {"tracking_entity": f"world/uav/{coop.leader}"} if coop.enabled else {}
    swarm = rrb.Spatial3DView(origin="world", name="swarm (seen from above)",
                              eye_controls=rrb.EyeControls3D(
                                  kind=rrb.Eye3DKind.Orbital, position=position,
                                  look_target=target, eye_up=(0.0, 1.0, 0.0), **follow))
    return rrb.Blueprint(
        rrb.Horizontal(
            swarm,
            rrb.Vertical(
                _link_view(rrb, scn, "rssi_dbm", "RSSI (dBm), with the sensitivity"),
                _link_view(rrb, scn, "pointing_error_deg",
                           "pointing error of steerable links (deg)"),
                _link_view(rrb, scn, "delivered_ratio", "frames delivered (ratio, last 1 s)"),
                rrb.Tabs(
                    rrb.TextLogView(origin="events", name="events"),
                    *([rrb.TimeSeriesView(origin="plots/formation/error_m",
                                          name="formation error (m)"),
                       rrb.TimeSeriesView(origin="plots/formation/lambda_r",
                                          name="lambda_R of the live graph")]
                      if scn.cooperative.enabled else []),
                    rrb.TimeSeriesView(origin="plots/estimation",
                                       name="estimate position sd (m)"),
                    rrb.TimeSeriesView(origin="plots/nodes", name="node step time (ms)"),
                    rrb.TimeSeriesView(origin="plots/run", name="real-time factor"),
                    rrb.TextDocumentView(origin="legend", name="legend"),
                    active_tab="formation error (m)" if scn.cooperative.enabled else None,
                ),
            ),
            column_shares=[3, 2]),
        rrb.TimePanel(timeline="sim_time"))
