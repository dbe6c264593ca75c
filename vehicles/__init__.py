"""The simulated flight controller: mobility intent, kinematics, GPS, antenna plates.

Pure models (`mobility`, `kinematics`, `gps`, `plates`, `sim`), the MAVLink
boundary (`wire`) and the process shell (`node`). A vehicle knows nothing of
other UAVs.
"""


class VehicleError(Exception):
    """Base class of every error raised by the vehicles package."""
