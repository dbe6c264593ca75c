"""Named random streams: every random draw in swarmlink comes from one of these.

A stream is keyed by (seed, sysid, purpose), built with
``SeedSequence(seed, spawn_key=...)`` exactly as ``SeedSequence(seed).spawn``
builds its children, so streams are independent, reproducible, and adding a
vehicle does not reshuffle the others.
"""

from __future__ import annotations

import numpy as np

MOBILITY = 1
GPS = 2
CHANNEL = 3
ONBOARD = 4
GPS_VELOCITY = 5  # the receiver's Doppler velocity noise (its own stream: the fixes keep theirs)
DYNAMICS = 6  # a dynamics vehicle's drag process
PARTICLES = 7  # a companion's particle filter of one neighbour (`peer_stream`)


def stream(seed: int, sysid: int, purpose: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sysid, purpose)))


def peer_stream(seed: int, sysid: int, purpose: int, peer: int) -> np.random.Generator:
    """UAV ``sysid``'s stream for ``purpose`` about neighbour ``peer`` (one per pair)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sysid, purpose, peer)))


def app_stream(seed: int, sysid: int, app: str) -> np.random.Generator:
    """An onboard app's own stream, keyed by its name (a CRC: the same on every machine);
    the avoidance slot's app gets `ONBOARD` itself."""
    import zlib

    return np.random.default_rng(np.random.SeedSequence(
        seed, spawn_key=(sysid, ONBOARD, zlib.crc32(app.encode()))))
