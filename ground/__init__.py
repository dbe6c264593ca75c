"""The ground side: launcher and clock master, recorder, batch and airspace tools, CLI."""


class GroundError(Exception):
    """Base class of every error raised by the ground package."""
