"""What every policy shares: the plan it returns, per-demo diagnostics, and its settings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import MatchResult
from tether.dropoff import DropoffConfig
from tether.errors import TetherError
from tether.safety import SafetyLimits
from tether.tasks import TaskSpec
from tether.world import World


class NoFeasibleDemoError(TetherError):
    """No candidate demo passed the checks; ``diagnostics`` says why for each."""

    def __init__(self, message: str, diagnostics: list[DemoDiagnostics]) -> None:
        super().__init__(message)
        self.diagnostics = diagnostics


@dataclass
class DemoDiagnostics:
    episode: int
    matches: dict[str, MatchResult]
    targets: NDArray[np.float64]  # (T, 3) triangulated waypoints W̃
    gaps: NDArray[np.float64]  # (T,) ray gaps
    feasible: bool
    reason: str | None
    score: float  # Σ‖W − W̃‖ (inf when infeasible)
    release_at: tuple[float, float] | None = None  # a relocated set-down's release point (x, y)


@dataclass
class Plan:
    actions: NDArray[np.float64]  # (M, 8) at the control rate
    source: int  # episode index of the warped demo
    waypoint_idx: NDArray[np.int64]
    targets: NDArray[np.float64]
    diagnostics: list[DemoDiagnostics]
    timings: dict[str, float] = field(default_factory=dict)  # seconds: matching, triangulation, warping
    release_at: tuple[float, float] | None = None  # where a relocated placement lets go (x, y)

    @property
    def decision_seconds(self) -> float:
        return float(sum(self.timings.values()))


@dataclass(frozen=True)
class PolicyConfig:
    cameras: tuple[str, str] = ("left", "right")
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    min_confidence: float = 0.0  # matches below this make the demo infeasible
    retime: bool = True
    control_hz: float = 15.0
    dropoff: DropoffConfig = field(default_factory=DropoffConfig)

    @classmethod
    def for_world(cls, world: World, task: TaskSpec | None = None) -> PolicyConfig:
        """Workspace bounds and control rate taken from the world; with ``task``, the drop-off
        check is on when the task puts its object on a fixed surface (table, shelf)."""
        ws = world.workspace
        limits = SafetyLimits(workspace_min=ws.minimum, workspace_max=ws.maximum)
        dropoff = DropoffConfig(enabled=task is not None and task.places_on_surface)
        return cls(limits=limits, control_hz=world.control_hz, dropoff=dropoff)
