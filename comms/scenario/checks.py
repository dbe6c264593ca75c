"""Cross-checks of the sections that tie vehicles together: ``[cooperative]``, ``[game]``
and ``[hosts]``.

Run by the scenario parser once every section has parsed without error, so the
records are complete; each problem goes to ``issues`` with its key path.
"""

from __future__ import annotations

from comms.scenario.records import Scenario
from comms.scenario.schema import Issues


def game_checks(s: Scenario, issues: Issues) -> None:
    """The pursuer and the evader are two vehicles of the scenario, each with dynamics."""
    g = s.game
    if not g.enabled and not g.evader:
        return
    ids = set(s.sysids)
    for role, who in (("pursuer", g.pursuer), ("evader", g.evader)):
        if who not in ids:
            issues.add(f"game.{role}", "the sysid of a vehicle in the scenario", f"{who}")
        elif not s.vehicle(who).dynamics.enabled:
            issues.add(f"game.{role}", "a vehicle with [[vehicle]] dynamics (the game's plant "
                       "is v' = -K v + a)", f"vehicle {who} without dynamics")
    if g.pursuer == g.evader:
        issues.add("game.evader", "a vehicle other than the pursuer", f"{g.evader}")


def cooperative_checks(s: Scenario, issues: Issues) -> None:
    """Followers and the leader exist and differ, each heard state comes over a radio link,
    and every follower is reached from the leader along the edges it hears."""
    coop = s.cooperative
    if not coop.enabled:
        return
    ids, links = set(s.sysids), set(s.links())
    if coop.leader not in ids:
        issues.add("cooperative.leader", "the sysid of a vehicle in the scenario",
                   f"{coop.leader}")
    agents = {f.sysid for f in coop.followers}
    seen: set[int] = set()
    for i, f in enumerate(coop.followers):
        path = f"cooperative.follower[{i}]"
        if f.sysid not in ids or f.sysid == coop.leader or f.sysid in seen:
            issues.add(f"{path}.sysid", "the sysid of a vehicle other than the leader, once",
                       f"{f.sysid}")
        seen.add(f.sysid)
        for j, who in enumerate(f.hears):
            if who not in agents | {coop.leader} or who == f.sysid:
                issues.add(f"{path}.hears[{j}]", "the leader or another follower",
                           f"{who}")
            elif (who, f.sysid) not in links:
                issues.add(f"{path}.hears[{j}]", f"a sysid with a radio link to {f.sysid} "
                           "(radio.topology)", f"{who}, not linked")
    reached, grew = {coop.leader}, True
    while grew:
        new = {f.sysid for f in coop.followers if set(f.hears) & reached} - reached
        reached |= new
        grew = bool(new)
    for i, f in enumerate(coop.followers):
        if f.sysid not in reached:
            issues.add(f"cooperative.follower[{i}].hears", "a follower the leader's state "
                       "reaches along the edges its followers hear (a spanning tree)",
                       f"follower {f.sysid} unreached")


def host_checks(s: Scenario, issues: Issues, ids: set[int]) -> None:
    """Each placed sysid exists and is placed once; one channel host at most; agents need
    an endpoint to connect to."""
    placed: dict[int, str] = {}
    for h in s.hosts:
        unknown = [who for who in h.sysids if who not in ids]
        if unknown:
            shown = ", ".join(map(str, unknown[:8])) + (f" and {len(unknown) - 8} more"
                                                       if len(unknown) > 8 else "")
            issues.add(f"hosts.{h.name}.sysids", "sysids of vehicles in the scenario",
                       f"unknown sysid{'s' if len(unknown) > 1 else ''} {shown}")
        for who in h.sysids:
            if who in unknown:
                continue
            if who in placed:
                issues.add(f"hosts.{h.name}.sysids", "each vehicle on one host",
                           f"sysid {who}, already on {placed[who]}")
            placed.setdefault(who, h.name)
        if not h.sysids and not h.channel:
            issues.add(f"hosts.{h.name}", "sysids or channel = true", "nothing to run")
    channel = [h.name for h in s.hosts if h.channel]
    if len(channel) > 1:
        issues.add("hosts", "the channel on one host at most", f"on {', '.join(channel)}")
    if s.hosts and not s.bus.listen:
        issues.add("bus.listen", "the endpoint the agents of [hosts] connect to", "none")
