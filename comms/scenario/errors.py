"""The one error a scenario raises: every problem at once, one line each."""

from __future__ import annotations

from comms import CommsError


class ScenarioError(CommsError):
    """Raised with every problem of a scenario; ``errors`` holds one line each."""

    def __init__(self, errors: list[str]) -> None:
        super().__init__("\n".join(errors))
        self.errors = errors
