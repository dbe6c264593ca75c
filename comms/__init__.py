"""Air-to-air channel model and the bus shared by every swarmlink process.

`comms` is the base package: the Zenoh session factory (`bus`), the key table
(`keys`), the MAVLink codec (`codec`), the lockstep protocol (`lockstep`), the
scenario schema every process reads (`scenario`) and the frame helpers
(`angles`, `geo`). It imports no other swarmlink package.
"""


class CommsError(Exception):
    """Base class of every error raised by the comms package."""
