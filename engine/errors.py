"""Errors the engine raises; they carry what a job record needs to explain a failure."""

from __future__ import annotations


class SimulationFailed(RuntimeError):
    """A run-time guard tripped: the state can no longer be trusted."""

    def __init__(self, reason: str, *, quantity: str, time_s: float, particle: int | None = None,
                 diagnostics: dict | None = None):
        super().__init__(reason)
        self.reason = reason
        self.quantity = quantity
        self.time_s = time_s
        self.particle = particle
        self.diagnostics = diagnostics or {}

    def as_dict(self) -> dict:
        return {"reason": self.reason, "quantity": self.quantity, "time_s": self.time_s,
                "particle": self.particle, "diagnostics": self.diagnostics}


class Cancelled(RuntimeError):
    """The caller asked the run to stop (checked between chunks)."""
