"""Counts over committed attempts: what the judge said, what was true, what it cost in time.

Attempts per hour are attempts over the wall-clock of the run from its start to its last commit
(episode writing, judge waits, homing and resets included): each record carries the time since
the previous commit, so the sum over a resumed run is the time it actually ran.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tether.play.record import AttemptRecord


def confusion(records: list[AttemptRecord]) -> dict[str, Any]:
    """The judge's verdicts against the simulator's truth, over executed, judged attempts."""
    pairs = [(bool(r.verdict), bool(r.truth.success)) for r in records
             if r.executed and r.verdict is not None and r.truth is not None and r.truth.success is not None]
    tp = sum(v and t for v, t in pairs)
    fp = sum(v and not t for v, t in pairs)
    fn = sum(t and not v for v, t in pairs)
    tn = sum(not v and not t for v, t in pairs)
    n = len(pairs)
    return {
        "n": n, "tp": tp, "fp": fp, "fn": fn, "tn": tn,
        "precision": tp / (tp + fp) if tp + fp else None,
        "recall": tp / (tp + fn) if tp + fn else None,
        "accuracy": (tp + tn) / n if n else None,
    }


@dataclass
class PlayStats:
    attempts: int = 0
    executed: int = 0
    successes: int = 0  # the judge said yes
    true_successes: int = 0  # the simulator's predicate said yes (sim only)
    unjudged: int = 0  # executed, but the judge failed: neither success nor failure
    infeasible: int = 0
    aborted: int = 0
    planner_failures: int = 0
    evaluator_failures: int = 0
    planner_retries: int = 0
    evaluator_retries: int = 0
    empty_plans: int = 0
    planner_failure_reasons: Counter[str] = field(default_factory=Counter)
    evaluator_failure_reasons: Counter[str] = field(default_factory=Counter)
    interventions: Counter[str] = field(default_factory=Counter)  # detected (the scene was reset)
    interventions_truth: Counter[str] = field(default_factory=Counter)  # needed, by truth
    per_task: dict[str, dict[str, int]] = field(default_factory=dict)
    wall_s: float = 0.0
    stage_s: Counter[str] = field(default_factory=Counter)
    with_truth: int = 0  # attempts a simulator scored
    privileged_attempts: int = 0

    @property
    def success_rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0

    @property
    def true_success_rate(self) -> float | None:
        return self.true_successes / self.with_truth if self.with_truth else None

    @property
    def attempts_per_hour(self) -> float:
        return self.attempts / (self.wall_s / 3600.0) if self.wall_s > 0 else 0.0

    def add(self, rec: AttemptRecord) -> None:
        self.attempts += 1
        self.wall_s += rec.wall_s
        self.stage_s.update(rec.timings)
        self.privileged_attempts += int(rec.privileged)
        task = rec.task or "-"
        row = self.per_task.setdefault(task, {"attempts": 0, "successes": 0, "true_successes": 0})
        row["attempts"] += 1
        if rec.plan.error:
            self.planner_failures += 1
            self.planner_failure_reasons[rec.plan.failure or "invalid"] += 1
        self.planner_retries += len(rec.plan.retries)
        if not rec.plan.tasks:
            self.empty_plans += 1
        if rec.act is not None:
            self.infeasible += int(rec.act.infeasible)
            self.aborted += int(rec.act.aborted)
            self.executed += int(rec.act.executed)
        if rec.judge is not None:
            if rec.judge.error is not None:
                self.evaluator_failures += 1
                self.evaluator_failure_reasons[rec.judge.failure or "invalid"] += 1
            self.evaluator_retries += len(rec.judge.retries)
            if rec.executed and rec.judge.verdict is None:
                self.unjudged += 1
        if rec.success:
            self.successes += 1
            row["successes"] += 1
        if rec.truth is not None:
            self.with_truth += 1
            if rec.truth.success:
                self.true_successes += 1
                row["true_successes"] += 1
            if rec.truth.intervention:
                self.interventions_truth[rec.truth.intervention] += 1
        if rec.intervention:
            self.interventions[rec.intervention] += 1

    @classmethod
    def of(cls, records: list[AttemptRecord]) -> PlayStats:
        s = cls()
        for r in records:
            s.add(r)
        return s

    def time_split(self) -> dict[str, float]:
        """Mean seconds per attempt in each stage (the rest of the wall-clock is overhead)."""
        n = max(self.attempts, 1)
        split = {k: v / n for k, v in sorted(self.stage_s.items())}
        split["other"] = max(self.wall_s / n - sum(split.values()), 0.0)
        return split

    def summary(self) -> dict[str, Any]:
        return {
            "attempts": self.attempts,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "true_successes": self.true_successes if self.with_truth else None,
            "true_success_rate": self.true_success_rate,
            "unjudged": self.unjudged,
            "interventions": int(sum(self.interventions.values())),
            "interventions_truth": int(sum(self.interventions_truth.values())) if self.with_truth else None,
            "attempts_per_hour": self.attempts_per_hour,
            "wall_s": self.wall_s,
            "seconds_per_attempt": dict(self.time_split()) if self.attempts else {},
            "per_task": {t: v for t, v in sorted(self.per_task.items()) if t != "-"},
            "executed": self.executed,
            "infeasible": self.infeasible,
            "aborted": self.aborted,
            "planner_failures": self.planner_failures,
            "evaluator_failures": self.evaluator_failures,
            "planner_retries": self.planner_retries,
            "planner_failures_by_reason": dict(self.planner_failure_reasons),
            "evaluator_failures_by_reason": dict(self.evaluator_failure_reasons),
            "evaluator_retries": self.evaluator_retries,
            "empty_plans": self.empty_plans,
            "interventions_by_cause": dict(self.interventions),
            "interventions_truth_by_cause": dict(self.interventions_truth),
            "privileged_attempts": self.privileged_attempts,
        }


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a rate k/n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (float(max(0.0, c - h)), float(min(1.0, c + h)))


def newcombe(k1: int, n1: int, k2: int, n2: int, z: float = 1.96) -> tuple[float, float]:
    """95 % interval of the difference of rates k1/n1 - k2/n2 from the two Wilson intervals
    (Newcombe's hybrid score method): what "is row 1 below row 2 by more than x" needs."""
    p1, p2 = k1 / max(n1, 1), k2 / max(n2, 1)
    (l1, u1), (l2, u2) = wilson(k1, n1, z), wilson(k2, n2, z)
    d = p1 - p2
    return (float(d - np.hypot(p1 - l1, u2 - p2)), float(d + np.hypot(u1 - p1, p2 - l2)))


PREDICATES = ("location", "upright", "on_table", "in_reach")
SCORED_LOCATIONS = ("table", "shelf", "bowl", "fallen")


def claim_matches(seen: dict[str, Any], true: dict[str, Any]) -> dict[str, bool]:
    """Which of an estimate's claims about one object match the truth, where the truth is defined:
    a location only where the simulator names one (not "other" or "gripper": a turned-over bowl is
    "other" to it), standing and reach only for an object on the table."""
    out = {"on_table": bool(seen.get("on_table")) == bool(true.get("on_table"))}
    if true.get("location") in SCORED_LOCATIONS:
        out["location"] = seen.get("location") == true["location"]
    if true.get("on_table"):
        out["upright"] = (seen.get("upright") is not False) == bool(true.get("upright"))
        out["in_reach"] = bool(seen.get("in_reach")) == bool(true.get("in_reach"))
    return out


def estimate_scores(records: list[AttemptRecord]) -> dict[str, Any]:
    """The scene estimate the records kept (vision) against what the simulator knew, per predicate,
    over the planner's views (before) and the scenes after each attempt."""
    hits = dict.fromkeys(PREDICATES, 0)
    n = dict.fromkeys(PREDICATES, 0)
    for r in records:
        if r.truth is None:
            continue
        for seen, true in ((r.seen_before, r.truth.before), (r.seen, r.truth.after)):
            if not seen or not true:
                continue
            for role, s in seen.items():
                t = true.get(role)
                if t is None:
                    continue
                for p, ok in claim_matches(s, t).items():
                    n[p] += 1
                    hits[p] += int(ok)
    return {p: {"accuracy": hits[p] / n[p] if n[p] else None, "n": n[p], "ci95": wilson(hits[p], n[p])}
            for p in PREDICATES}


def planner_scores(records: list[AttemptRecord]) -> dict[str, Any]:
    """How often the plan's first task was applicable and on a shortest way to the target (by truth)."""
    marks = [bool(r.truth.plan_correct) for r in records
             if r.truth is not None and r.truth.plan_correct is not None]
    k = sum(marks)
    return {"correct": k, "n": len(marks), "rate": k / len(marks) if marks else None,
            "ci95": wilson(k, len(marks))}


def detector_scores(records: list[AttemptRecord]) -> dict[str, Any]:
    """The intervention detector against the truth's causes, attempt by attempt: recall (it saw a
    scene that needed a person) and false alarms (it reset a scene that did not)."""
    tp = fp = fn = tn = 0
    for r in records:
        if r.truth is None:
            continue
        needed, seen = r.truth.intervention is not None, r.intervention is not None
        tp += needed and seen
        fn += needed and not seen
        fp += seen and not needed
        tn += not needed and not seen
    return {"tp": tp, "fp": fp, "fn": fn, "tn": tn,
            "recall": tp / (tp + fn) if tp + fn else None, "recall_ci95": wilson(tp, tp + fn),
            "false_alarm_rate": fp / (fp + tn) if fp + tn else None}


def truth_intervention_events(records: list[AttemptRecord]) -> int:
    """Times the scene came to need a person, by truth: a need that persists over attempts (because
    the detector missed it) is one event; it ends with a reset or when the scene recovers."""
    events, active = 0, False
    for r in records:
        needed = r.truth is not None and r.truth.intervention is not None
        if needed and not active:
            events += 1
        active = needed and r.intervention is None  # a reset ends it
    return events
