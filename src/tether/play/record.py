"""What one play attempt leaves behind: a frozen, typed :class:`AttemptRecord`, and its log.

The record is built stage by stage (plan → act → judge → truth → intervention), each stage a small
frozen record of what ran (its name, whether it was privileged), what it decided and how long it
took. The play log is one JSON line per committed attempt; counts, bandit, report and resume
are all rebuilt from it, so nothing reads free-form dictionaries.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from tether.errors import TetherError

LOG_NAME = "play_log.jsonl"
SCHEMA = 2  # 1: the free-form records of tether ≤ 2026-12-14


class PlayLogError(TetherError):
    """The play log cannot be read back (another schema, a corrupt line in the middle)."""


@dataclass(frozen=True)
class PlanStep:
    """The planner's answer for this attempt's target (after a fallback, if it failed)."""

    target: str
    tasks: tuple[str, ...]  # empty when no plan was found
    planner: str  # the planner whose plan is used
    privileged: bool
    error: str | None = None  # the configured planner's failure, when a fallback planned instead
    fallback_error: str | None = None
    calls: int = 0  # requests the configured planner made (retries included)
    retries: tuple[str, ...] = ()  # why each retry happened (e.g. "http 429", "timeout")
    seconds: float = 0.0
    failure: str | None = None  # why the configured planner failed, in one word ("timeout", "malformed")
    network: dict[str, Any] | None = None  # the call's requests, bytes and images (VLM planners)

    @property
    def task(self) -> str | None:
        return self.tasks[0] if self.tasks else None


@dataclass(frozen=True)
class ActStep:
    """The policy's decision for the plan's first task and what the world did with it."""

    task: str
    correspondence: str
    privileged: bool  # the matcher (or a cross-view matcher) read simulator truth
    candidates: tuple[str, ...] = ()  # bandit arms that were matched and fitted
    arm: str | None = None  # the arm whose demo was warped
    source: int | None = None  # that demo's id in the policy
    infeasible: bool = False
    reason: str | None = None  # why no demo fitted, or why the world aborted
    executed: bool = False
    aborted: bool = False
    views: tuple[str, ...] = ()  # saved pictures of an infeasible scene
    place_at: tuple[float, float] | None = None  # where play chose to set the object down (spread drop-offs)
    decision_s: float = 0.0
    execute_s: float = 0.0  # wall-clock of the rollout


@dataclass(frozen=True)
class JudgeStep:
    """The judge's verdict: True/False, or None when it could not judge (unjudged, not failed)."""

    judge: str
    privileged: bool
    verdict: bool | None
    reason: str = ""
    error: str | None = None
    calls: int = 0
    retries: tuple[str, ...] = ()
    seconds: float = 0.0  # time the judge itself took
    wait_s: float = 0.0  # time play waited for it (0 when it finished in the background)
    failure: str | None = None  # why it failed, in one word ("timeout", "malformed", ...)
    network: dict[str, Any] | None = None  # the call's requests, bytes and images (VLM judges)


@dataclass(frozen=True)
class TruthStep:
    """What the simulator knew (privileged; only scores, never steers play). None on a robot."""

    success: bool | None  # the task's predicate, for executed attempts
    reason: str | None
    intervention: str | None  # whether the scene needed a person, by truth
    scene: dict[str, Any] | None  # object poses after the attempt (resume restores them)
    before: dict[str, Any] | None = None  # per role: true location, upright, on table, in reach
    after: dict[str, Any] | None = None  # the same after the attempt
    plan_correct: bool | None = None  # the plan's first task applicable and on a shortest way to the target


@dataclass(frozen=True)
class AttemptRecord:
    attempt: int
    plan: PlanStep
    act: ActStep | None
    judge: JudgeStep | None
    truth: TruthStep | None
    detector: str  # the intervention detector that ran
    detector_privileged: bool
    intervention: str | None = None  # what the detector saw; the scene was then reset
    seen_before: dict[str, Any] | None = None  # the scene estimate the planner read (vision), per role
    seen: dict[str, Any] | None = None  # the scene estimate after the attempt
    episode: int | None = None  # index of the rollout in the play dataset
    started: float = 0.0  # unix time the attempt started
    wall_s: float = 0.0  # wall-clock since the previous commit (or the start of the run)
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    world: int = 0  # which world ran it (tether play --workers N runs worlds 0..N-1)
    schema: int = SCHEMA

    # --- conveniences the loop, the bandit and the report share ---------------------------------

    @property
    def task(self) -> str | None:
        return self.act.task if self.act is not None else self.plan.task

    @property
    def executed(self) -> bool:
        return self.act is not None and self.act.executed

    @property
    def verdict(self) -> bool | None:
        return self.judge.verdict if self.judge is not None else None

    @property
    def success(self) -> bool:
        """A success as far as play knows it: the judge said so (truth only scores)."""
        return self.verdict is True

    @property
    def privileged(self) -> bool:
        """Whether any component that steered this attempt read simulator truth."""
        parts = [self.plan.privileged, self.detector_privileged]
        if self.act is not None:
            parts.append(self.act.privileged)
        if self.judge is not None:
            parts.append(self.judge.privileged)
        return any(parts)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> AttemptRecord:
        if d.get("schema") != SCHEMA:
            raise PlayLogError(f"attempt record of schema {d.get('schema', 1)}; this tether reads schema "
                               f"{SCHEMA} (the log was written by another version: start a new --out)")
        return cls(
            attempt=int(d["attempt"]),
            plan=_load(PlanStep, d["plan"]),
            act=None if d.get("act") is None else _load(ActStep, d["act"]),
            judge=None if d.get("judge") is None else _load(JudgeStep, d["judge"]),
            truth=None if d.get("truth") is None else _load(TruthStep, d["truth"]),
            detector=str(d["detector"]),
            detector_privileged=bool(d["detector_privileged"]),
            intervention=d.get("intervention"),
            seen_before=d.get("seen_before"),
            seen=d.get("seen"),
            episode=d.get("episode"),
            started=float(d.get("started", 0.0)),
            wall_s=float(d.get("wall_s", 0.0)),
            timings={k: float(v) for k, v in (d.get("timings") or {}).items()},
            world=int(d.get("world", 0)),
        )


T = TypeVar("T")


_TUPLES = ("tasks", "candidates", "views", "retries", "place_at")


def _load(cls: type[T], d: dict[str, Any]) -> T:
    names = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = set(d) - set(names)
    if unknown:
        raise PlayLogError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
    kw = {k: tuple(v) if isinstance(v, list) and k in _TUPLES else v for k, v in d.items()}
    try:
        return cls(**kw)
    except TypeError as exc:
        raise PlayLogError(f"{cls.__name__}: {exc}") from exc


def parse_log(data: bytes, path: Path) -> tuple[list[AttemptRecord], int]:
    """The committed records of a log's bytes and how many bytes they fill; a torn last line is
    left out (a bad line anywhere else is an error naming ``path``)."""
    records, good = [], 0
    lines = data.splitlines(keepends=True)
    for n, line in enumerate(lines):
        try:
            raw = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError):
            if n < len(lines) - 1:
                raise PlayLogError(f"{path}: line {n + 1} is not JSON, and is not the last line "
                                   "(a torn write is only ever the last)") from None
            break
        if not line.endswith(b"\n"):
            break
        records.append(AttemptRecord.from_json(raw))
        good += len(line)
    return records, good


def read_log(path: Path) -> list[AttemptRecord]:
    """Committed attempt records; a torn last line (a kill mid-write) is dropped and cut off."""
    if not path.exists():
        return []
    data = path.read_bytes()
    records, good = parse_log(data, path)
    if good < len(data):
        with open(path, "r+b") as f:
            f.truncate(good)
    return records


def append_log(path: Path, rec: AttemptRecord) -> None:
    """One line per attempt, fsynced: the attempt's commit point in the log."""
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(rec.to_json(), default=float) + "\n")
        f.flush()
        os.fsync(f.fileno())
