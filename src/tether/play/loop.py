"""Autonomous functional play: pick a target, plan, act, judge, commit, intervene — in any World.

One attempt is a pipeline of small stages, each returning a frozen record:
home → observe → target → plan → act (the Tether policy over the UCB bandit's top-k demos) →
judge (in the background for an asynchronous judge, e.g. a VLM) → commit (episode, then log
line) → intervene (a detector decides whether the scene needs a person; the resetter resets it).
With ``add_successes`` (``tether play --grow``), successful rollouts also join the demo library.

The loop talks to the world only through :class:`tether.world.World`. A world that has a truth
handle (the simulator) may pass it: it then *scores* each attempt (the task's predicate, whether
a person was needed) and keeps the scene for resume, but never steers play unless a component
that says it is privileged was chosen (the ``symbolic`` planner, the ``sim`` judge or detector,
the ``oracle`` matcher); every record says which ran.

Crash safety: an attempt is committed by appending its episode to the play dataset and then one
JSON line to ``play_log.jsonl``; the episode's metadata carries the same record, so a kill between
the two is repaired on restart. Counts, bandit, library and scene are rebuilt from the committed
records, so a restarted run loses nothing committed and duplicates nothing.

Two halves: an :class:`AttemptRunner` holds one world and everything that touches it (planner,
policies, judge, detector, the reset) and turns an attempt index, its target and a view of the
bandit into a finished attempt; a :class:`PlayDriver` holds what play shares (the settings check,
the demo library, success counts, the bandit, the one dataset writer and the log) and commits.
:class:`PlayLoop` is the two in one process, one attempt after another;
``tether.play.parallel.ParallelPlayLoop`` drives runners in Ray actors, one world each.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tether.correspondence.base import Matcher
from tether.correspondence.feature_cache import FeatureCache
from tether.correspondence.registry import make_matcher
from tether.data import EpisodeDataset
from tether.data.encoded import EncodedEpisode
from tether.episode import Episode
from tether.errors import TetherError
from tether.interfaces import EvaluatorError, Judge, JudgeContext, Planner, PlannerError, PlanReply, Verdict
from tether.perception.cell import CellSetup
from tether.perception.estimator import SceneEstimator
from tether.play.bandit import UCBBandit
from tether.play.config import PlayConfig, check_or_save
from tether.play.interventions import InterventionDetector, Resetter
from tether.play.planners import bfs_plan
from tether.play.record import (
    LOG_NAME,
    ActStep,
    AttemptRecord,
    JudgeStep,
    PlanStep,
    TruthStep,
    append_log,
    read_log,
)
from tether.play.registry import BuildContext, make_detector, make_judge, make_planner
from tether.play.spread import DropoffSpreader
from tether.play.stats import PlayStats
from tether.play.targets import sample_target
from tether.play.vision import estimate_summary
from tether.policies import DemoDiagnostics, NoFeasibleDemoError, Plan, PolicyConfig, TetherPolicy
from tether.policies.tether import Relocate
from tether.summary import DemoSummary, feature_cache_dir, load_summaries, summarize_stored
from tether.tasks import TaskLibrary
from tether.world import Observation, Recording, World

PLAY_EPISODE_OFFSET = 1_000_000  # play episodes' ids in the policy, apart from the demos'
LEARN_DEMOS = 5  # demos per task the scene estimator learns what things look like from
_ERR = 8000  # characters of an error message kept in a record (VLM errors quote the reply whole)


class PlayTruth(Protocol):
    """What the loop asks of a world's privileged handle: scores and scene keeping, never steering."""

    privileged: bool

    def evaluate(self, task: str, before: str) -> Any: ...  # .success, .reason

    def needs_intervention(self) -> str | None: ...

    def object_state(self) -> dict[str, Any]: ...

    def restore(self, objects: dict[str, Any]) -> None: ...

    def role_state(self) -> dict[str, dict[str, Any]]: ...  # role -> location, upright, ...


@dataclass
class _Pending:
    """An attempt that ran but is not committed yet (its judge may still be working)."""

    rec: AttemptRecord
    episode: Episode | None
    verdict: Future[Verdict] | None
    judge_started: float
    files: dict[str, bytes] = field(default_factory=dict)


@dataclass
class FinishedAttempt:
    """An attempt with its verdict, ready to commit: what a world hands the driver."""

    rec: AttemptRecord
    episode: Episode | EncodedEpisode | None  # encoded where a worker ran it (tether.data.encoded)
    files: dict[str, bytes] = field(default_factory=dict)  # run-relative path -> bytes (saved views)


def attempt_rng(seed: int, index: int) -> np.random.Generator:
    """The randomness of attempt ``index``: target, bandit ties and resets draw from it in turn."""
    return np.random.default_rng([seed, index, 17])


def open_play_dataset(root: Path, observation: Observation, fps: float) -> EpisodeDataset:
    """The play dataset at ``root``, created with the observation's cameras if it is new."""
    cams = {c: (k.height, k.width) for c, k in observation.calibrations.items()}
    if (root / "meta" / "info.json").exists():
        ds = EpisodeDataset.open(root)
        if ds.cameras != cams or ds.fps != int(round(fps)):
            raise TetherError(f"{root}: existing dataset has cameras {ds.cameras} at {ds.fps} Hz, but this "
                              f"world records {cams} at {fps:g} Hz")
        return ds
    return EpisodeDataset.create(root, int(round(fps)), cams)


class AttemptRunner:
    """One world's side of play: the stages of an attempt, from homing to the finished record.

    The shared state of play (success counts, the bandit, the dataset) stays with the driver;
    an attempt gets its target, its random stream, the bandit (live in one process, a copy in a
    worker) and this world's earlier attempts as arguments. ``summaries`` and ``arms`` are the
    demo library (shared with the driver in one process, a worker's own copy else).
    """

    def __init__(
        self,
        world: World,
        config: PlayConfig,
        *,
        reset: Resetter,
        library: TaskLibrary,
        summaries: dict[str, list[DemoSummary]],
        arms: dict[str, dict[str, int]],
        truth: PlayTruth | None = None,
        truth_detector: InterventionDetector | None = None,
        cell: CellSetup | None = None,
        world_id: int = 0,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if config.demos is None:
            raise TetherError("play needs --demos: a dataset with demos of every task of the library")
        self.cfg = config
        self.world = world
        self.truth = truth
        self.truth_detector = truth_detector  # scores interventions by truth (never resets anything)
        self.cell = cell
        self._estimator: SceneEstimator | None = None
        self.reset_scene = reset
        self.library = library
        self.summaries = summaries
        self.arms = arms  # task -> arm id -> policy episode id
        self.world_id = world_id
        self.log = log or (lambda _msg: None)
        self.demo_root = Path(config.demos)
        self._matcher: Matcher | None = None
        ctx = BuildContext(self.library, world, truth, self.matcher,
                           self.estimator if cell is not None else None, dict(config.planner_options))
        self.planner = make_planner(config.planner, ctx)
        # a fallback that is the planner itself would only fail again the same way
        self.fallback = (make_planner(config.fallback_planner, replace(ctx, options={}))
                         if config.fallback_planner and config.fallback_planner != config.planner else None)
        self.judge = make_judge(config.evaluator, replace(ctx, options=dict(config.evaluator_options)))
        self.detector = make_detector(config.detector, replace(ctx, options={}))
        if cell is not None and self._estimator is None:
            try:  # learned at set-up, so every record keeps what vision saw, even when nothing used it
                self.estimator()
            except TetherError as exc:
                self.log(f"warning: no scene estimates in the records: {exc}")
                self.cell = None
        self.spreader: DropoffSpreader | None = None
        if config.spread_dropoffs:
            if self._estimator is None:
                raise TetherError("spreading drop-offs needs the scene estimate of the two views (the cell's "
                                  "set-up), to keep the chosen spots clear of the other objects")
            self.spreader = DropoffSpreader(self._estimator, self.library, self.summaries, config.seed,
                                            config.spread, log=self.log)
        self.policies: dict[str, TetherPolicy] = {}
        self._files: dict[str, bytes] = {}
        self._pool = ThreadPoolExecutor(max_workers=1)

    def start(self, history: Sequence[AttemptRecord]) -> None:
        """Set the scene up: as this world's last committed attempt left it, or a fresh one."""
        last = history[-1].truth if history else None
        if history:
            if self.truth is not None and last is not None and last.scene is not None:
                self.truth.restore(last.scene)
        else:
            self.reset_scene(np.random.default_rng([self.cfg.seed, self.world_id, 99]), "start of play")

    # --- set-up ------------------------------------------------------------------------------

    def matcher(self) -> Matcher:
        """The correspondence backend (built once; shared by the policies and the correspondence judge)."""
        if self._matcher is None:
            self._matcher = make_matcher(self.cfg.correspondence, truth=self.truth)
        return self._matcher

    def estimator(self) -> SceneEstimator:
        """The scene-state estimator, learned once from the cell's set-up and the demos (of any
        task of the dataset whose spec says what it moves: a role needs a task that moves it)."""
        if self._estimator is None:
            if self.cell is None:
                raise TetherError("vision components need the cell's set-up (empty views and layout)")
            specs = {**TaskLibrary.default().specs, **self.library.specs}
            ds = EpisodeDataset.open(self.demo_root)
            demos = [d for task in ds.tasks if task in specs
                     for d in (self.summaries.get(task) or load_summaries(ds, task, limit=LEARN_DEMOS))]
            self._estimator = SceneEstimator.learn(self.cell, demos, specs)
        return self._estimator

    def _policy(self, task: str) -> TetherPolicy:
        if task not in self.policies:
            if not self.summaries.get(task):
                raise TetherError(f"no demos for task {task!r}")
            config = PolicyConfig.for_world(self.world, self.library.get(task))
            self.policies[task] = TetherPolicy(self.summaries[task], self.matcher(), config,
                                               feature_cache=FeatureCache(feature_cache_dir(self.demo_root)))
        return self.policies[task]

    def add_demo(self, task: str, arm: str, pid: int, summary: DemoSummary) -> None:
        """A play success joins the library (and the task's policy, if it was built)."""
        self.summaries[task].append(summary)
        self.arms[task][arm] = pid
        if task in self.policies:
            self.policies[task].demos.append(summary)

    # --- the stages of one attempt -------------------------------------------------------------

    def _plan(self, obs: Observation, target: str) -> PlanStep:
        specs = list(self.library.specs.values())
        t0 = time.perf_counter()
        error: str | None = None
        calls = 0
        retries: tuple[str, ...] = ()
        stats = None
        try:
            reply = self.planner.plan(obs, target, specs)
            calls, retries, stats = reply.calls, tuple(reply.retries), reply.stats
        except PlannerError as exc:
            error = str(exc)[:_ERR]
            calls, retries, stats = exc.calls, tuple(exc.retries), exc.stats
            then = f"; falling back to {self.fallback.name}" if self.fallback else ""
            self.log(f"planner failed ({exc}){then}")
            reply, fallback_error = self._fallback(obs, target, specs)
            if reply is None:
                return PlanStep(target, (), self.planner.name, self.planner.privileged, error, fallback_error,
                                calls, retries, time.perf_counter() - t0, _failure(exc),
                                None if stats is None else stats.as_dict())
            return PlanStep(target, tuple(reply.tasks), reply.backend or self.fallback.name, reply.privileged,
                            error, None, calls, retries, time.perf_counter() - t0, _failure(exc),
                            None if stats is None else stats.as_dict())
        return PlanStep(target, tuple(reply.tasks), reply.backend or self.planner.name, reply.privileged,
                        None, None, calls, retries, time.perf_counter() - t0, None,
                        None if stats is None else stats.as_dict())

    def _fallback(self, obs: Observation, target: str, specs: list[Any]
                  ) -> tuple[PlanReply | None, str | None]:
        if self.fallback is None:
            return None, "no fallback planner"
        try:
            return self.fallback.plan(obs, target, specs), None
        except PlannerError as exc:
            return None, str(exc)[:_ERR]

    def _candidates(self, policy: TetherPolicy, task: str, obs: Observation, rng: np.random.Generator,
                    bandit: UCBBandit, relocate: Relocate | None = None
                    ) -> tuple[list[str], dict[str, DemoDiagnostics]]:
        """The bandit's top k among the demos that fit this scene.

        An infeasible pick never wastes an attempt and a failing favourite cannot trap play in one
        scene; demos are matched k at a time down the UCB ranking, so a library that grows with
        play's successes does not slow every decision.
        """
        arms = list(self.arms.get(task, {}))
        ranked = bandit.select(task, arms, len(arms), rng)
        seen: dict[str, DemoDiagnostics] = {}
        feasible: list[str] = []
        for i in range(0, len(ranked), self.cfg.top_k):
            chunk = ranked[i : i + self.cfg.top_k]
            diags, _ = policy.assess(obs, [self.arms[task][a] for a in chunk], relocate)
            by_episode = {g.episode: g for g in diags}
            for a in chunk:
                seen[a] = by_episode[self.arms[task][a]]
                if seen[a].feasible:
                    feasible.append(a)
            if len(feasible) >= self.cfg.top_k:
                break
        if not feasible:
            why = "; ".join(f"demo {g.episode}: {g.reason}" for g in list(seen.values())[:3])
            raise NoFeasibleDemoError(f"no feasible demo ({why})", list(seen.values()))
        return feasible[: self.cfg.top_k], seen

    def _act(self, index: int, obs: Observation, task: str, rng: np.random.Generator, bandit: UCBBandit,
             recent: Sequence[AttemptRecord] = ()) -> tuple[ActStep, Plan | None, Episode | None]:
        policy = self._policy(task)
        base = ActStep(task, self.cfg.correspondence, policy.privileged)
        t0 = time.perf_counter()
        try:
            relocate = None if self.spreader is None else self.spreader.relocator(index, obs, task, recent)
            candidates, seen = self._candidates(policy, task, obs, rng, bandit, relocate)
            plan = policy.plan(obs, diagnostics=[seen[a] for a in candidates])
        except NoFeasibleDemoError as exc:
            views = self._save_views(index, obs) if self.cfg.save_infeasible_views else ()
            return replace(base, infeasible=True, reason=str(exc)[:_ERR], views=views,
                           decision_s=time.perf_counter() - t0), None, None
        decision = time.perf_counter() - t0
        arm = next(a for a in candidates if self.arms[task][a] == plan.source)
        if plan.release_at is not None and self.spreader is not None:
            base = replace(base, place_at=self.spreader.spot(task, plan.source, plan.release_at))
        spec = self.library.get(task)
        t1 = time.perf_counter()
        recording = Recording(task, spec.instruction, {"source": "play"})
        outcome = self.world.execute(plan.actions, record=recording)
        step = replace(base, candidates=tuple(candidates), arm=arm, source=plan.source,
                       executed=outcome.steps > 0, aborted=outcome.aborted, reason=outcome.reason,
                       decision_s=decision, execute_s=time.perf_counter() - t1)
        episode = outcome.episode if outcome.completed else None
        return step, plan, episode

    def _judge(self, before: Observation, after: Observation, task: str, plan: Plan
               ) -> tuple[Future[Verdict], float]:
        """The verdict as a future: computed now for a synchronous judge, in the background else."""
        source = next((d for d in self.summaries[task] if d.episode == plan.source), None)
        ctx = JudgeContext(self.library.get(task), source, plan.targets)
        started = time.perf_counter()
        if getattr(self.judge, "asynchronous", False):
            return self._pool.submit(self.judge.judge, before, after, ctx), started
        fut: Future[Verdict] = Future()
        try:
            fut.set_result(self.judge.judge(before, after, ctx))
        except EvaluatorError as exc:
            fut.set_exception(exc)
        return fut, started

    def _save_views(self, index: int, obs: Observation) -> tuple[str, ...]:
        """The scene an infeasible attempt saw (no rollout records it otherwise), as PNGs the
        driver writes when it commits the attempt (a worker may run on another machine)."""
        import cv2

        names = []
        for cam, img in obs.images.items():
            name = f"infeasible/{index:06d}-{cam}.png"
            ok, png = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
            if ok:
                self._files[name] = png.tobytes()
                names.append(name)
        return tuple(names)

    def _save_estimate(self, index: int, obs: Observation) -> None:
        """What vision saw when the scene was reset: the estimate drawn over both views."""
        import cv2

        from tether.perception.viz import draw_estimate

        est = self._estimator
        assert est is not None
        e = est.estimate(obs)
        est.estimate_images(obs.images, obs.frame_id)  # its masks, for the picture
        cams = est.setup.cameras
        truth = None if self.truth is None else {r: v["location"] for r, v in self.truth.role_state().items()}
        img = draw_estimate({c: obs.images[c] for c in cams}, obs.calibrations, e, est.last_masks, truth)
        ok, png = cv2.imencode(".png", np.ascontiguousarray(img[..., ::-1]))
        if ok:  # written by the driver when it commits the attempt, as the infeasible views
            self._files[f"interventions/{index:06d}.png"] = png.tobytes()

    def attempt(self, index: int, target: str, rng: np.random.Generator, bandit: UCBBandit,
                recent: Sequence[AttemptRecord]) -> _Pending:
        """Run attempt ``index`` towards ``target`` (its judge may still be working when it returns).

        ``rng`` is the attempt's stream after the driver drew the target from it; ``recent`` are
        this world's earlier attempts (the intervention detector looks back over them).
        """
        started = time.time()
        timings: dict[str, float] = {}
        self._files = {}

        def timed(stage: str, t0: float) -> None:
            timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0

        def home_and_look() -> Observation:
            t = time.perf_counter()
            self.world.go_home()
            timed("home", t)
            t = time.perf_counter()
            obs = self.world.observe()
            timed("observe", t)
            return obs

        before = home_and_look()
        plan_step = self._plan(before, target)
        timings["plan"] = plan_step.seconds
        act: ActStep | None = None
        plan: Plan | None = None
        episode: Episode | None = None
        verdict: Future[Verdict] | None = None
        judge_started = 0.0
        truth_before = self.truth.role_state() if self.truth is not None else None
        truth_success: tuple[bool | None, str | None] = (None, None)
        after = before  # nothing moved unless the policy acted
        if plan_step.task is not None:
            act, plan, episode = self._act(index, before, plan_step.task, rng, bandit, recent)
            timings["decide"] = act.decision_s
            timings["execute"] = act.execute_s
            if act.executed and plan is not None:
                after = home_and_look()  # judged as the next attempt will see it: the arm back home
                if self.truth is not None:  # scored once, right after the rollout
                    o = self.truth.evaluate(act.task, before.frame_id)
                    truth_success = (bool(o.success), str(o.reason))
                t = time.perf_counter()
                verdict, judge_started = self._judge(before, after, act.task, plan)
                timed("judge", t)
        t = time.perf_counter()
        progress = bool(truth_success[0]) if self.detector.privileged else False
        if verdict is not None and verdict.done() and verdict.exception() is None:
            progress = progress or bool(verdict.result().success)
        cause = self.detector.detect(after, recent, progress)
        timed("detect", t)
        seen_before = seen = None
        if self._estimator is not None:
            seen_before = estimate_summary(self._estimator.estimate(before))
            seen = estimate_summary(self._estimator.estimate(after))
        truth = None
        if self.truth is not None:
            true_cause = (self.truth_detector.detect(after, recent, bool(truth_success[0]))
                          if self.truth_detector is not None else self.truth.needs_intervention())
            truth = TruthStep(truth_success[0], truth_success[1], true_cause, self.truth.object_state(),
                              truth_before, self.truth.role_state(),
                              plan_correct(self.library, truth_before, plan_step))
        if cause is not None:
            self.log(f"intervention: {cause}; resetting the scene")
            if self._estimator is not None:
                self._save_estimate(index, after)
            t = time.perf_counter()
            self.reset_scene(rng, cause)
            timed("reset", t)
            if truth is not None:
                truth = replace(truth, scene=self.truth.object_state())
        rec = AttemptRecord(index, plan_step, act, None, truth, self.detector.name, self.detector.privileged,
                            intervention=cause, seen_before=seen_before, seen=seen, started=started,
                            timings=timings, world=self.world_id)
        return _Pending(rec, episode, verdict, judge_started, self._files)

    def finish(self, p: _Pending) -> FinishedAttempt:
        """Wait for the attempt's verdict (if its judge is still working) and put it in the record."""
        rec = p.rec
        timings = dict(rec.timings)
        judge_step = None
        if p.verdict is not None:
            t = time.perf_counter()
            try:
                v = p.verdict.result()
                judge_step = JudgeStep(v.backend or self.judge.name, bool(v.privileged), bool(v.success),
                                       v.reasoning[:_ERR], None, v.calls, tuple(v.retries),
                                       time.perf_counter() - p.judge_started,
                                       network=None if v.stats is None else v.stats.as_dict())
            except EvaluatorError as exc:
                judge_step = JudgeStep(self.judge.name, bool(self.judge.privileged), None, "",
                                       str(exc)[:_ERR], exc.calls, tuple(exc.retries),
                                       time.perf_counter() - p.judge_started,
                                       failure=_failure(exc),
                                       network=None if exc.stats is None else exc.stats.as_dict())
            wait = time.perf_counter() - t
            judge_step = replace(judge_step, wait_s=wait)
            timings["judge_wait"] = wait
        rec = replace(rec, judge=judge_step, timings=timings)
        return FinishedAttempt(rec, p.episode, p.files)

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        if self._matcher is not None and hasattr(self._matcher, "close"):
            self._matcher.close()  # e.g. the oracle's render-only worlds


class PlayDriver:
    """What play shares across worlds: the settings check, the demo library, success counts
    (target sampling), the UCB bandit, the one dataset writer and the log, and resume.

    It commits finished attempts in the order they arrive; counts, bandit and library are
    rebuilt from the committed records in that order on restart.
    """

    play_ds: EpisodeDataset  # opened by the subclass, once it knows the world's cameras

    def __init__(
        self,
        config: PlayConfig,
        *,
        world_info: dict[str, Any] | None = None,
        allow_changed: bool = False,
        on_attempt: Callable[[AttemptRecord, PlayStats], None] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        # rates are over real time (time.time), start to end: a pause of the (virtual) machine
        # counts, which the monotonic clock was seen to miss
        self.t_start = time.time()
        self.cfg = config
        self.out = Path(config.out)
        self.on_attempt = on_attempt
        self.log = log or (lambda _msg: None)
        self.changed = check_or_save(config, world_info or {}, allow_changed=allow_changed)
        if self.changed:
            self.log(f"warning: resuming with changed settings: {'; '.join(self.changed)}")
        self.library = TaskLibrary.from_toml(config.library) if config.library else TaskLibrary.default()
        if config.demos is None:
            raise TetherError("play needs --demos: a dataset with demos of every task of the library")
        self.demo_root = Path(config.demos)
        self.bandit = UCBBandit()
        self.stats = PlayStats()
        self.success_counts: Counter[str] = Counter()
        self.summaries: dict[str, list[DemoSummary]] = {}
        self.arms: dict[str, dict[str, int]] = {}  # task -> arm id -> policy episode id
        self.records: list[AttemptRecord] = []  # in commit order
        self._last_commit = self.t_start
        self._load_library()

    def _load_library(self) -> None:
        ds = EpisodeDataset.open(self.demo_root)
        missing = [t for t in self.library.names if t not in ds.tasks]
        if missing:
            raise TetherError(f"{self.demo_root}: no demos for task(s) {', '.join(missing)}")
        for task in self.library.names:
            demos = load_summaries(ds, task, limit=self.cfg.demos_per_task)
            if not demos:
                raise TetherError(f"{self.demo_root}: no successful demos of task {task!r}")
            self.summaries[task] = demos
            self.arms[task] = {f"demo:{d.episode}": d.episode for d in demos}

    def _add_play_demo(self, rec: AttemptRecord) -> None:
        task, idx = rec.task, rec.episode
        if idx is None or task is None or task not in self.summaries:
            return
        pid = PLAY_EPISODE_OFFSET + int(idx)
        if any(d.episode == pid for d in self.summaries[task]):
            return
        ep = self.play_ds.read(int(idx), load_frames=False)  # the whole video is not needed
        try:
            s = summarize_stored(self.play_ds, int(idx), ep, pid)
        except TetherError:
            return  # e.g. a rollout whose gripper never toggled cannot be a source demo
        self._add_demo(task, f"play:{idx}", pid, s)

    def _add_demo(self, task: str, arm: str, pid: int, summary: DemoSummary) -> None:
        self.summaries[task].append(summary)
        self.arms[task][arm] = pid

    # --- resume ------------------------------------------------------------------------------

    def _apply(self, rec: AttemptRecord) -> None:
        """Fold one committed record into counts, bandit and library."""
        self.records.append(rec)
        self.stats.add(rec)
        update_bandit(self.bandit, rec)
        if rec.success and rec.task is not None:
            self.success_counts[rec.task] += 1
            # a success that left the scene needing a person (a fruit put in the bowl that then
            # fell over) is not one to copy: as a source demo it would teach the same end
            if self.cfg.add_successes and not rec.intervention:
                self._add_play_demo(rec)

    def _resume(self) -> None:
        """Fold the committed records back in, in commit order (the play dataset must be open)."""
        log_path = self.out / LOG_NAME
        records = read_log(log_path)
        logged = {r.attempt for r in records}
        # episodes committed to the dataset whose log line was lost in a kill (only ever the last
        # attempt committed, so appending it keeps the commit order)
        for m in self.play_ds.episodes_meta():
            raw = (m.get("metadata") or {}).get("play")
            if raw and raw["attempt"] not in logged:
                rec = replace(AttemptRecord.from_json(raw), episode=int(m["index"]))
                append_log(log_path, rec)
                records.append(rec)
                logged.add(rec.attempt)
        for rec in records:
            self._apply(rec)
        if records:
            self.log(f"resumed after {len(records)} attempts")

    def history(self, world_id: int) -> list[AttemptRecord]:
        """The committed attempts of one world, in order (what its intervention detector sees)."""
        return [r for r in self.records if r.world == world_id]

    def todo(self, total: int) -> list[int]:
        """The attempt indices below ``total`` not committed yet, lowest first: after a kill with
        several worlds the committed ones may have gaps, and those are run first."""
        done = {r.attempt for r in self.records}
        return [i for i in range(total) if i not in done]

    def _target(self, index: int) -> tuple[str, np.random.Generator]:
        """Attempt ``index``'s target, drawn from the success counts as they are now, and its
        random stream (which the world goes on drawing from)."""
        rng = attempt_rng(self.cfg.seed, index)
        return sample_target(rng, self.success_counts, self.library.names, self.cfg.temperature), rng

    def _commit(self, f: FinishedAttempt) -> AttemptRecord:
        """Store the attempt (its files, episode, then its log line), then fold it into the state."""
        rec = f.rec
        t = time.perf_counter()
        for name, data in f.files.items():
            path = self.out / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        if f.episode is not None:
            ep = f.episode
            ep.success = rec.verdict  # None: unjudged, neither a success nor a failure
            ep.metadata["play"] = rec.to_json()
            rec = replace(rec, episode=self.play_ds.append(ep))
        done = time.perf_counter()
        now = time.time()
        rec = replace(rec, wall_s=now - self._last_commit,
                      timings={**rec.timings, "commit": done - t})
        self._last_commit = now
        append_log(self.out / LOG_NAME, rec)
        self._apply(rec)
        if self.on_attempt is not None:
            self.on_attempt(rec, self.stats)
        return rec


class PlayLoop(PlayDriver):
    """Runs play in one world, one attempt after another. Construct, then :meth:`run`; safe to kill
    and run again. An asynchronous judge (a VLM) works on one attempt while the next one runs."""

    def __init__(
        self,
        world: World,
        config: PlayConfig,
        *,
        reset: Resetter,
        truth: PlayTruth | None = None,
        truth_detector: InterventionDetector | None = None,
        cell: CellSetup | None = None,
        world_info: dict[str, Any] | None = None,
        allow_changed: bool = False,
        on_attempt: Callable[[AttemptRecord, PlayStats], None] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        super().__init__(config, world_info=world_info, allow_changed=allow_changed, on_attempt=on_attempt,
                         log=log)
        self.runner = AttemptRunner(world, config, reset=reset, library=self.library,
                                    summaries=self.summaries, arms=self.arms, truth=truth,
                                    truth_detector=truth_detector, cell=cell, log=self.log)
        self.play_ds = open_play_dataset(self.out / "play", world.observe(), world.control_hz)
        self._resume()
        self.runner.start(self.history(0))

    # the world's components, as attributes of the loop (tests and the CLI swap and read them)
    world = property(lambda self: self.runner.world)
    truth = property(lambda self: self.runner.truth)
    policies = property(lambda self: self.runner.policies)
    truth_detector = property(lambda self: self.runner.truth_detector)
    cell = property(lambda self: self.runner.cell)

    def estimator(self) -> SceneEstimator:
        return self.runner.estimator()

    @property
    def planner(self) -> Planner:
        return self.runner.planner

    @planner.setter
    def planner(self, planner: Planner) -> None:
        self.runner.planner = planner

    @property
    def judge(self) -> Judge:
        return self.runner.judge

    @judge.setter
    def judge(self, judge: Judge) -> None:
        self.runner.judge = judge

    @property
    def detector(self) -> InterventionDetector:
        return self.runner.detector

    @detector.setter
    def detector(self, detector: InterventionDetector) -> None:
        self.runner.detector = detector

    @property
    def components(self) -> dict[str, str]:
        """The names of the planner, judge and detector that run (for summaries)."""
        return {"planner": self.planner.name, "evaluator": self.judge.name, "detector": self.detector.name}

    def matcher(self) -> Matcher:
        return self.runner.matcher()

    def _add_demo(self, task: str, arm: str, pid: int, summary: DemoSummary) -> None:
        self.runner.add_demo(task, arm, pid, summary)  # the runner shares the library's dicts

    def _attempt(self, index: int) -> _Pending:
        target, rng = self._target(index)
        return self.runner.attempt(index, target, rng, self.bandit, self.history(0))

    # --- the run ------------------------------------------------------------------------------

    def run(self, attempts: int | None = None) -> PlayStats:
        """Play until ``attempts`` (the config's by default) are committed in total."""
        total = attempts if attempts is not None else self.cfg.attempts
        todo = iter(self.todo(total))
        pending: _Pending | None = None
        try:
            while self.stats.attempts + (pending is not None) < total:
                nxt = self._attempt(next(todo))
                if pending is not None:
                    self._commit(self.runner.finish(pending))
                pending, nxt = nxt, None  # nxt let go: its episode's frame memory is reused (sim.frames)
                if pending.verdict is None or pending.verdict.done():
                    self._commit(self.runner.finish(pending))
                    pending = None
            if pending is not None:
                self._commit(self.runner.finish(pending))
        finally:
            self.runner.close()
        return self.stats

    def close(self) -> None:
        self.runner._pool.shutdown(wait=False)


def _failure(exc: PlannerError | EvaluatorError) -> str:
    """One word for why a planner or judge failed: the network's reason, or "invalid" (a reply
    that arrived but did not pass the checks, or a local component's error)."""
    return exc.stats.failure if exc.stats is not None and exc.stats.failure else "invalid"


def plan_correct(library: TaskLibrary, truth: dict[str, Any] | None, step: PlanStep) -> bool | None:
    """Whether the plan's first task can run in the true scene and leads towards the target on a
    shortest way (as the task-library search on the true state would); None without truth."""
    if truth is None:
        return None
    state = {r: v["location"] for r, v in truth.items()}
    try:
        best = bfs_plan(library, state, step.target)
    except PlannerError:
        return None  # no plan exists from the true state: nothing to be correct about
    first = step.task
    if first is None or not library.applicable(first, state):
        return False
    if first == step.target:
        return True
    try:
        rest = bfs_plan(library, library.apply(first, state), step.target)
    except PlannerError:
        return False
    return len(rest) == len(best) - 1


def update_bandit(bandit: UCBBandit, rec: AttemptRecord) -> None:
    """Reward the arm an executed, judged attempt warped from (1 for a success)."""
    if rec.executed and rec.verdict is not None and rec.act is not None and rec.act.arm and rec.task:
        bandit.update(rec.task, rec.act.arm, 1.0 if rec.verdict else 0.0)


def recent_positions(records: Sequence[AttemptRecord]) -> list[dict[str, Any] | None]:
    """Object positions after each attempt, from the privileged record (sim) — for scorers."""
    return [None if r.truth is None or r.truth.scene is None else
            {n: np.asarray(p["position"], float) for n, p in r.truth.scene.items()} for r in records]
