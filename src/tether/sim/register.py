"""Registers the simulator's privileged components with the method's registries (on import)."""

from __future__ import annotations

from typing import Any

from tether.correspondence.base import Matcher
from tether.correspondence.registry import register_matcher
from tether.policies import Policy, register_policy
from tether.summary import DemoSummary


def _oracle(*, truth: Any = None, **kw: Any) -> Matcher:
    from tether.sim.oracle import OracleMatcher

    if truth is None:
        from tether.errors import TetherError

        raise TetherError("the oracle matcher reads the simulator's truth: pass truth=SimWorld.truth")
    return OracleMatcher(truth, **kw)


def _pose_oracle(demos: list[DemoSummary], *, truth: Any = None, config: Any = None, **_: Any) -> Policy:
    from tether.sim.pose_oracle import PoseOraclePolicy

    if truth is None:
        from tether.errors import TetherError

        raise TetherError("the pose-oracle baseline reads true object poses: pass truth=SimWorld.truth")
    return PoseOraclePolicy(demos, truth, config)


def _play_components() -> None:
    import tether.sim.play  # noqa: F401  (registers symbolic / sim)


register_matcher("oracle", _oracle, privileged=True, overwrite=True)
register_policy("pose-oracle", _pose_oracle, privileged=True, overwrite=True)
_play_components()
