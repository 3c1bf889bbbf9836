"""Policies that turn an observation into a plan, by name (``make_policy``).

``tether`` (the Tether policy) and ``replay`` are built in; worlds register their privileged
baselines when they are loaded (the simulator's ``pose-oracle``, which reads true object poses).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

from tether.correspondence.base import Matcher
from tether.correspondence.feature_cache import FeatureCache
from tether.errors import TetherError
from tether.policies.base import DemoDiagnostics, NoFeasibleDemoError, Plan, PolicyConfig
from tether.policies.replay import ReplayPolicy
from tether.policies.tether import TetherPolicy
from tether.summary import DemoSummary
from tether.world import Observation

__all__ = [
    "DemoDiagnostics",
    "NoFeasibleDemoError",
    "Plan",
    "Policy",
    "PolicyConfig",
    "ReplayPolicy",
    "TetherPolicy",
    "make_policy",
    "register_policy",
    "registered_policies",
]


@runtime_checkable
class Policy(Protocol):
    name: str

    @property
    def privileged(self) -> bool: ...

    def plan(self, observation: Observation, candidates: Sequence[int] | None = None) -> Plan: ...


PolicyFactory = Callable[..., Policy]


def _tether(demos: list[DemoSummary], *, matcher: Matcher, config: PolicyConfig | None = None,
            cross_view: Matcher | None = None, feature_cache: FeatureCache | None = None,
            **_: Any) -> Policy:
    return TetherPolicy(demos, matcher, config, cross_view, feature_cache=feature_cache)


def _replay(demos: list[DemoSummary], **kw: Any) -> Policy:
    return ReplayPolicy(TetherPolicy(demos, kw["matcher"], kw.get("config"), kw.get("cross_view"),
                                     feature_cache=kw.get("feature_cache")))


_FACTORIES: dict[str, PolicyFactory] = {"tether": _tether, "replay": _replay}
# which policies need a correspondence matcher (the others read poses from a truth handle)
NEEDS_MATCHER = {"tether", "replay"}


# which policies read privileged truth: only they are handed make_policy's ``truth=``
PRIVILEGED: set[str] = set()


def register_policy(name: str, factory: PolicyFactory, *, needs_matcher: bool = False,
                    privileged: bool = False, overwrite: bool = False) -> None:
    if name in _FACTORIES and not overwrite:
        raise ValueError(f"a policy named {name!r} is already registered (pass overwrite=True)")
    _FACTORIES[name] = factory
    if needs_matcher:
        NEEDS_MATCHER.add(name)
    else:
        NEEDS_MATCHER.discard(name)
    if privileged:
        PRIVILEGED.add(name)
    else:
        PRIVILEGED.discard(name)


def registered_policies() -> tuple[str, ...]:
    return tuple(_FACTORIES)


def make_policy(name: str, demos: list[DemoSummary], **kwargs: Any) -> Policy:
    """``make_policy("tether", demos, matcher=m, config=c)``; privileged ones take ``truth=``."""
    factory = _FACTORIES.get(name)
    if factory is None:
        raise TetherError(f"unknown policy {name!r}; known policies: {', '.join(sorted(_FACTORIES))} "
                          "(simulator baselines register when tether.sim is imported)")
    if not demos:
        raise TetherError(f"policy {name!r} needs at least one demo summary")
    if name in NEEDS_MATCHER and kwargs.get("matcher") is None:
        raise TetherError(f"policy {name!r} needs a correspondence matcher")
    truth = kwargs.pop("truth", None)
    if name in PRIVILEGED:
        if truth is None:
            raise TetherError(f"policy {name!r} is privileged: it needs the world's truth handle (truth=...)")
        kwargs["truth"] = truth  # a non-privileged policy never receives it
    return factory(demos, **kwargs)
