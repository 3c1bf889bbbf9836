"""Evaluating a policy in simulation: seeded trials, success from the simulator's predicates.

Trial scenes are drawn from seeds disjoint from the demos' (the demo recorder seeds with the task
name; trials seed with a fixed salt), laid out for the task's precondition, optionally with a
semantic variant (apple, strawberry, basket, cup) swapped in. The policy sees only the world's
observations; the harness itself is privileged (it lays out scenes and reads the predicates).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tether.correspondence.feature_cache import FeatureCache
from tether.correspondence.registry import default_matcher, make_matcher
from tether.data import EpisodeDataset
from tether.data.encoded import EncodedEpisode
from tether.episode import Episode
from tether.errors import TetherError
from tether.policies import (
    NEEDS_MATCHER,
    NoFeasibleDemoError,
    Policy,
    PolicyConfig,
    TetherPolicy,
    make_policy,
)
from tether.sim.challenge.config import scene_for
from tether.sim.config import SceneConfig
from tether.sim.tasks import get_task, instruction
from tether.sim.world import SimWorld
from tether.summary import DemoSummary, feature_cache_dir, load_summaries
from tether.tasks import TaskLibrary
from tether.world import Recording

if TYPE_CHECKING:
    from tether.sim.workers import SimWorkers

# dense where torch is installed, else sift (tether.correspondence.registry.default_matcher)
DEFAULT_CORRESPONDENCE = default_matcher()
TRIAL_SALT = 7919
NOISE_SALT = 1  # a trial's camera noise: its own stream beside the scene's


def trial_rng(seed: int, trial: int) -> np.random.Generator:
    return np.random.default_rng([seed, TRIAL_SALT, trial])


def trial_noise_seed(seed: int, trial: int) -> list[int]:
    """The seed of a trial's camera noise and light drift (``SimWorld.seed_noise``): its own stream
    beside the scene's, so a trial looks the same whatever ran before it."""
    return [seed, TRIAL_SALT, trial, NOISE_SALT]


def task_spec(task: str):
    """The method's spec of a sim task (drop-off check, instruction), if it is a play task."""
    return TaskLibrary.default().specs.get(task)


@dataclass
class TrialResult:
    trial: int
    success: bool
    infeasible: bool
    reason: str
    source: int | None
    decision_s: float
    timings: dict[str, float] = field(default_factory=dict)


@dataclass
class EvalResult:
    task: str
    policy: str
    correspondence: str
    num_demos: int
    variant: str
    trials: int
    successes: int
    infeasible: int
    mean_decision_s: float
    results: list[TrialResult] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "policy": self.policy,
            "correspondence": self.correspondence,
            "num_demos": self.num_demos,
            "variant": self.variant,
            "trials": self.trials,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "infeasible": self.infeasible,
            "mean_decision_s": self.mean_decision_s,
        }

    def to_dict(self) -> dict[str, Any]:
        return {**self.summary(), "results": [asdict(r) for r in self.results]}


def _warn_if_other_world(demos: str | Path, cfg: SceneConfig) -> None:
    """Demos from another world may be the point (distractors added, a camera moved), so warn."""
    from tether.sim.demos import scene_mismatch

    if (why := scene_mismatch(demos, cfg)) is not None:
        warnings.warn(f"{why}; warped plans may miss", stacklevel=3)


def _demos_and_world(task: str, demos: str | Path, num_demos: int, config: SceneConfig | None,
                     variant: str | None) -> tuple[list[DemoSummary], SimWorld]:
    """The task's demo summaries (an error if there are none) and a world to run them in."""
    get_task(task)
    summaries = load_summaries(demos, task, limit=num_demos)
    if not summaries:
        raise TetherError(f"{demos}: no successful demos of task {task!r}")
    cfg = scene_for(task, config)  # a challenge task brings its own scene
    _warn_if_other_world(demos, cfg)
    return summaries, SimWorld(cfg, variant=variant)


@dataclass(frozen=True)
class EvalCell:
    """What one evaluation runs its trials with (a cell of the policy table): a Ray worker builds
    the same world and policy from it as the sequential run does."""

    task: str
    demos: str
    policy: str = "tether"
    correspondence: str = DEFAULT_CORRESPONDENCE
    num_demos: int = 10
    variant: str | None = None
    config: SceneConfig | None = None
    matcher_kwargs: tuple[tuple[str, Any], ...] = ()
    cross_view: str | None = None
    record: bool = False  # trials come back with their episodes


class TrialRunner:
    """One world and one policy for a cell; runs any of its seeded trials.

    A trial depends on its seed and index only (the scene is laid out afresh, the arm reset), so
    trials may run in any order, in any process, and give the same results.
    """

    def __init__(self, cell: EvalCell) -> None:
        self.cell = cell
        summaries, self.world = _demos_and_world(cell.task, cell.demos, cell.num_demos, cell.config,
                                                 cell.variant)
        self.num_demos = len(summaries)
        pconf = PolicyConfig.for_world(self.world, task_spec(cell.task))
        needs_matcher = cell.policy in NEEDS_MATCHER
        matcher = (make_matcher(cell.correspondence, truth=self.world.truth, **dict(cell.matcher_kwargs))
                   if needs_matcher else None)
        xview = (make_matcher(cell.cross_view, truth=self.world.truth)
                 if cell.cross_view and needs_matcher else None)
        self._matchers = [m for m in (matcher, xview) if m is not None]
        cache = FeatureCache(feature_cache_dir(cell.demos))
        self.policy: Policy = make_policy(cell.policy, summaries, matcher=matcher, config=pconf,
                                          cross_view=xview, feature_cache=cache, truth=self.world.truth)

    def run(self, seed: int, trial: int) -> tuple[TrialResult, Episode | None]:
        """Trial ``trial`` of seed ``seed``: its result, and its episode when the cell records."""
        world, task = self.world, self.cell.task
        world.truth.reset_scene(trial_rng(seed, trial), task)
        world.seed_noise(trial_noise_seed(seed, trial))  # the cameras' noise, the light's drift
        obs = world.observe()
        t0 = time.perf_counter()
        try:
            plan = self.policy.plan(obs)
        except NoFeasibleDemoError as exc:
            return TrialResult(trial, False, True, str(exc), None, time.perf_counter() - t0), None
        decision = time.perf_counter() - t0
        meta = {"source": self.cell.policy, "source_episode": plan.source, "trial": trial, "seed": seed}
        rec = Recording(task, instruction(task, world), meta) if self.cell.record else None
        out = world.execute(plan.actions, record=rec)
        if out.aborted:
            ok, reason = False, f"aborted: {out.reason}"
        else:
            o = world.truth.evaluate(task, obs.frame_id)
            ok, reason = o.success, o.reason
        if out.episode is not None:
            out.episode.success = ok
        return TrialResult(trial, ok, False, reason, plan.source, decision, plan.timings), out.episode

    def close(self) -> None:
        for m in self._matchers:
            if hasattr(m, "close"):
                m.close()  # the oracle's render-only worlds
        self.world.close()


def make_cell(
    task: str,
    demos: str | Path,
    *,
    policy: str = "tether",
    correspondence: str = DEFAULT_CORRESPONDENCE,
    num_demos: int = 10,
    variant: str | None = None,
    config: SceneConfig | None = None,
    matcher_kwargs: dict[str, Any] | None = None,
    cross_view: str | None = None,
    record: bool = False,
) -> EvalCell:
    """The cell that :func:`evaluate_policy` runs (an unknown task fails here, before any work)."""
    get_task(task)
    cfg = scene_for(task, config)  # a challenge task brings its own scene (the cell carries it)
    _warn_if_other_world(demos, cfg)
    return EvalCell(task, str(demos), policy, correspondence, num_demos, variant, cfg,
                    tuple(sorted((matcher_kwargs or {}).items())), cross_view, record)


def _demos_used(cell: EvalCell) -> int:
    """How many demos a cell's policy gets; loading them here also fills the summary cache once,
    before any worker needs it (an error if there are none)."""
    used = len(load_summaries(cell.demos, cell.task, limit=cell.num_demos))
    if not used:
        raise TetherError(f"{cell.demos}: no successful demos of task {cell.task!r}")
    return used


def _result(cell: EvalCell, used: int, trials: int, results: list[TrialResult]) -> EvalResult:
    policy = cell.policy
    result = EvalResult(cell.task, policy, cell.correspondence if policy in NEEDS_MATCHER else "none", used,
                        cell.variant or "default", trials, 0, 0, 0.0, results)
    result.successes = sum(int(r.success) for r in results)
    result.infeasible = sum(int(r.infeasible) for r in results)
    times = [r.decision_s for r in result.results if not r.infeasible] or [0.0]
    result.mean_decision_s = float(np.mean(times))
    return result


def evaluate_policy(
    task: str,
    demos: str | Path,
    *,
    trials: int = 20,
    seed: int = 0,
    policy: str = "tether",
    correspondence: str = DEFAULT_CORRESPONDENCE,
    num_demos: int = 10,
    variant: str | None = None,
    config: SceneConfig | None = None,
    record_dir: str | Path | None = None,
    progress: Callable[[TrialResult], None] | None = None,
    matcher_kwargs: dict[str, Any] | None = None,
    cross_view: str | None = None,
    workers: SimWorkers | None = None,
) -> EvalResult:
    """Run ``trials`` seeded rollouts of a policy and count successes from the predicates.

    With ``workers`` (a pool of Ray actors, :class:`tether.sim.workers.SimWorkers`) the trials are
    spread over them; each trial keeps its seed, so the results are the sequential run's (the
    decision times aside). ``progress`` then sees trials in the order they finish.
    """
    cell = make_cell(task, demos, policy=policy, correspondence=correspondence, num_demos=num_demos,
                     variant=variant, config=config, matcher_kwargs=matcher_kwargs, cross_view=cross_view,
                     record=record_dir is not None)
    ds_out = None
    if record_dir is not None:
        from tether.sim.demos import open_or_create

        assert cell.config is not None
        ds_out = open_or_create(record_dir, cell.config)
    if workers is None:
        runner = TrialRunner(cell)
        try:
            results = _run_trials(lambda: ((t, runner.run(seed, t)) for t in range(trials)), ds_out, progress)
        finally:
            runner.close()
        used = runner.num_demos
    else:
        used = _demos_used(cell)
        results = _run_trials(lambda: workers.trials(cell, seed, trials), ds_out, progress)
    return _result(cell, used, trials, results)


def evaluate_cells(
    cells: list[EvalCell],
    workers: SimWorkers,
    *,
    trials: int = 20,
    seed: int = 0,
    done: Callable[[int, EvalResult, float], None] | None = None,
) -> list[EvalResult]:
    """Every cell's ``trials`` seeded trials at once on the workers; the results are each cell's
    sequential :func:`evaluate_policy` result (the decision times aside).

    A worker stays on one cell while it has trials left, and a free worker takes the next cell
    nobody works on (or helps the one with the most trials left), so each worker builds a cell's
    world, policy and demo features once instead of every worker building every cell. ``done``
    sees (cell index, result, seconds from the cell's first trial to its last) as cells finish.
    Cells that record episodes are not supported here (use :func:`evaluate_policy`).
    """
    if any(c.record for c in cells):
        raise TetherError("evaluate_cells does not record episodes; use evaluate_policy")
    if trials < 1:
        raise TetherError(f"trials must be at least 1, got {trials}")
    used = [_demos_used(c) for c in cells]  # the summary caches, filled once, by the driver
    got: list[dict[int, TrialResult]] = [{} for _ in cells]
    out: list[EvalResult | None] = [None] * len(cells)
    for j, trial, (res, _), span in workers.cell_trials([(c, seed, trials) for c in cells]):
        got[j][trial] = res
        if len(got[j]) == trials:
            out[j] = _result(cells[j], used[j], trials, [got[j][t] for t in range(trials)])
            if done is not None:
                done(j, out[j], span)
    return [r for r in out if r is not None]


def _run_trials(
    run: Callable[[], Iterable[tuple[int, tuple[TrialResult, Episode | EncodedEpisode | None]]]],
    ds_out: EpisodeDataset | None,
    progress: Callable[[TrialResult], None] | None,
) -> list[TrialResult]:
    """Collect trials as they finish; store their episodes in trial order (one writer)."""
    done: dict[int, tuple[TrialResult, Episode | EncodedEpisode | None]] = {}
    stored = 0
    for trial, (r, ep) in run():
        done[trial] = (r, ep)
        if progress is not None:
            progress(r)
        while stored in done:  # the next trial in order is in: store it and let its frames go
            r_s, ep_s = done[stored]
            if ds_out is not None and ep_s is not None:
                ds_out.append(ep_s)
            done[stored] = (r_s, None)
            stored += 1
    return [done[t][0] for t in sorted(done)]


def latency_split(result: EvalResult) -> dict[str, float]:
    """Mean seconds per decision spent matching, triangulating and warping."""
    rows = [r.timings for r in result.results if r.timings]
    keys = ("matching", "triangulation", "warping")
    return {k: float(np.mean([t.get(k, 0.0) for t in rows])) if rows else 0.0 for k in keys}


def run_with_pictures(
    task: str,
    demos: str | Path,
    out: str | Path,
    *,
    seed: int = 0,
    correspondence: str = DEFAULT_CORRESPONDENCE,
    num_demos: int = 10,
    variant: str | None = None,
    config: SceneConfig | None = None,
    video: bool = True,
    trial: int = 0,
    cross_view: str | None = None,
) -> dict[str, Any]:
    """One Tether rollout with the pictures a person wants: correspondences, 3-D paths, rollout.

    ``seed`` and ``trial`` pick the scene as :func:`evaluate_policy` does, so a trial of a table
    cell can be looked at (with the same ``cross_view`` check)."""
    from tether.viz import contact_sheet, correspondence_figure, save_image, save_video, trajectory_figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summaries, world = _demos_and_world(task, demos, num_demos, config, variant)
    try:
        policy = TetherPolicy(summaries, make_matcher(correspondence, truth=world.truth),
                              PolicyConfig.for_world(world, task_spec(task)),
                              make_matcher(cross_view, truth=world.truth) if cross_view else None,
                              feature_cache=FeatureCache(feature_cache_dir(demos)))
        world.truth.reset_scene(trial_rng(seed, trial), task)
        world.seed_noise(trial_noise_seed(seed, trial))  # as the trial's (TrialRunner.run)
        obs = world.observe()
        views = policy.views(obs)
        report: dict[str, Any] = {"task": task, "seed": seed, "trial": trial,
                                  "correspondence": correspondence, "cross_view": cross_view,
                                  "variant": variant or "default"}
        try:
            plan = policy.plan(obs)
        except NoFeasibleDemoError as exc:
            report.update(success=False, infeasible=True, reason=str(exc))
            best = None
            diags = exc.diagnostics
        else:
            best = next(d for d in summaries if d.episode == plan.source)
            diags = plan.diagnostics
        shown = best or summaries[0]
        g = next(x for x in diags if x.episode == shown.episode)
        fig = correspondence_figure(
            shown.images, shown.keypoints, {c: v.image for c, v in views.items()},
            {c: m.pixels for c, m in g.matches.items()}, {c: m.confidence for c, m in g.matches.items()},
            title=f"demo {shown.episode} -> scene ({correspondence}); score {g.score:.3f} m",
        )
        save_image(out / "correspondences.png", fig)
        report["demos"] = [
            {"episode": x.episode, "feasible": x.feasible, "reason": x.reason, "score": x.score,
             "ray_gaps": x.gaps.tolist(), "targets": x.targets.tolist()}
            for x in diags
        ]
        if best is not None:
            trajectory_figure(best.actions, plan.actions, best.waypoints, plan.targets,
                              out / "trajectory.png", title=f"{task}: demo {best.episode} warped")
            outcome = world.execute(plan.actions, record=Recording(task, instruction(task, world),
                                                                   {"source": "tether"}))
            o = world.truth.evaluate(task, obs.frame_id)
            ok, reason = (o.success, o.reason) if outcome.completed else (False, f"aborted: {outcome.reason}")
            ep = outcome.episode
            assert ep is not None
            ep.success = ok
            save_image(out / "rollout.png", contact_sheet(ep))
            if video:
                save_video(out / "rollout.mp4", ep)
            report.update(success=ok, infeasible=False, reason=reason, source=plan.source,
                          timings=plan.timings)
        return report
    finally:
        world.close()
