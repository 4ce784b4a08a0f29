"""Refused input: counted per kind and logged at most once a second (rclpy
throttles per call site, so one line a second for all kinds together), so a
flood of bad messages cannot flood the log; ``summary`` counts every kind."""
from __future__ import annotations


class Refusals:
    def __init__(self, logger, prefix: str = ""):
        self._logger = logger
        self._prefix = prefix
        self.counts = {}

    def refuse(self, what: str, reason: str):
        self.counts[what] = self.counts.get(what, 0) + 1
        self._logger.warn(f"{self._prefix}{what} refused: {reason}", throttle_duration_sec=1.0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        """``kind=count,...`` for a status message."""
        return ",".join(f"{k}={v}" for k, v in sorted(self.counts.items()))
