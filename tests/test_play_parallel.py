"""Play on Ray workers: N worlds, one driver and one dataset. A SIGKILL mid-run loses nothing that
was committed and repeats nothing; one worker plays what the sequential loop plays; the workers'
worlds go through the run's saved-settings check."""

import dataclasses
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from conftest import PLAY_LIBRARY
from ray_helpers import same_datasets, start_local_ray
from tether.data import EpisodeDataset
from tether.errors import ConfigError
from tether.play.config import PlayConfig, check_or_save
from tether.play.record import LOG_NAME, read_log

# conftest's two fruit tasks and one that moves the container
LIB = PLAY_LIBRARY + """
[tasks.bowl-table-shelf]
instruction = "pick up the bowl from the table and place it on the shelf"
preconditions = { container = "table" }
effects = { container = "shelf" }
requires_empty_container = true
"""
TASKS = ("pineapple-table-bowl", "pineapple-bowl-table", "bowl-table-shelf")  # both roles move (vision)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ray_local():
    start_local_ray()
    import ray.cloudpickle

    import test_play_parallel

    ray.cloudpickle.register_pickle_by_value(test_play_parallel)  # the stub worlds below


@pytest.fixture(scope="module")
def setup(tmp_path_factory, ray_local):
    from tether.sim.demos import ensure_demos_of
    from tether.sim.workers import SimWorkers

    root = tmp_path_factory.mktemp("play")
    demos = root / "demos"
    with SimWorkers(2) as pool:  # the same demos as one after another (tests/test_sim_workers.py)
        ensure_demos_of([(t, 10 * i) for i, t in enumerate(TASKS)], 1, demos, workers=pool)
    lib = root / "lib.toml"
    lib.write_text(LIB)
    return demos, lib


def _config(out, demos, lib, attempts, **kw):
    return PlayConfig(out=Path(out), attempts=attempts, seed=1, demos=demos, library=lib,
                      correspondence="oracle", demos_per_task=1, **kw)


def _untimed(rec):
    """A record without its clock readings (they differ between any two runs)."""
    act = rec.act and dataclasses.replace(rec.act, decision_s=0.0, execute_s=0.0)
    judge = rec.judge and dataclasses.replace(rec.judge, seconds=0.0, wait_s=0.0)
    return dataclasses.replace(rec, plan=dataclasses.replace(rec.plan, seconds=0.0), act=act, judge=judge,
                               started=0.0, wall_s=0.0, timings={})


def test_two_workers_killed_mid_run_resume_losing_and_repeating_nothing(setup, ray_local, tmp_path):
    from tether.sim.play import sim_play_loop

    demos, lib = setup
    out, total = tmp_path / "run", 6
    code = (
        "from pathlib import Path; from tether.play.config import PlayConfig\n"
        "from tether.sim.play import sim_play_loop\n"
        f"cfg = PlayConfig(out=Path({str(out)!r}), attempts={total}, seed=1, demos=Path({str(demos)!r}), "
        f"library=Path({str(lib)!r}), correspondence='oracle', demos_per_task=1)\n"
        "sim_play_loop(cfg, workers=2).run()\n"
    )
    # its own session: the kill takes the driver, its Ray and both workers at once, as a power cut
    proc = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            start_new_session=True)
    log = out / LOG_NAME
    deadline = time.time() + 600
    while time.time() < deadline and not (log.exists() and len(read_log(log)) >= 2) and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(1.0)  # both worlds are inside an attempt
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = read_log(log)
    assert 2 <= len(done_before) < total, "kill the run earlier: it finished before the kill"
    loop = sim_play_loop(_config(out, demos, lib, total), workers=2)
    try:
        assert loop.stats.attempts == len(done_before)  # counts resumed
        stats = loop.run()
    finally:
        loop.close()
    recs = read_log(log)
    assert sorted(r.attempt for r in recs) == list(range(total))  # each attempt once, gaps filled
    assert recs[: len(done_before)] == done_before  # nothing committed was rewritten
    assert {r.world for r in recs} == {0, 1}
    ds = EpisodeDataset.open(out / "play")
    in_ds = [m["metadata"]["play"]["attempt"] for m in ds.episodes_meta()]
    assert len(in_ds) == len(set(in_ds)) == stats.executed
    assert sorted(in_ds) == sorted(r.attempt for r in recs if r.executed)
    meta = ds.episodes_meta()
    assert all(meta[r.episode]["metadata"]["play"]["attempt"] == r.attempt for r in recs if r.executed)


def test_one_worker_plays_what_the_sequential_loop_plays(setup, ray_local, tmp_path):
    from tether.play.parallel import ParallelPlayLoop
    from tether.sim.config import load_config
    from tether.sim.play import SimPlayWorlds, sim_play_loop

    demos, lib = setup
    seq = sim_play_loop(_config(tmp_path / "seq", demos, lib, 3))
    try:
        seq.run()
        components = dict(seq.components)
    finally:
        seq.close()
        seq.world.close()
    assert components == {"planner": "vision", "evaluator": "vision", "detector": "vision"}  # the defaults
    par = ParallelPlayLoop(SimPlayWorlds(load_config(), None, lib), _config(tmp_path / "par", demos, lib, 3),
                           workers=1)
    try:
        par.run()
        assert par.components == components
    finally:
        par.close()
    a, b = read_log(tmp_path / "seq" / LOG_NAME), read_log(tmp_path / "par" / LOG_NAME)
    assert [_untimed(r) for r in a] == [_untimed(r) for r in b]
    assert len(a) == 3
    # the worker's episodes, encoded where they ran, are stored as the sequential loop stores its own
    # (the "play" metadata is the record, clock readings included)
    assert same_datasets(tmp_path / "seq" / "play", tmp_path / "par" / "play", ignore_metadata=("play",)) >= 1


class StubWorld:
    """Enough of a world for the settings check (which runs before anything is played)."""

    control_hz = 15.0

    def observe(self, cameras=None):
        return None


@dataclasses.dataclass(frozen=True)
class StubWorlds:
    scene: str | None = None  # None: every worker draws its own scene id

    def __call__(self, world_id):
        from tether.play.parallel import WorldParts

        return WorldParts(StubWorld(), lambda rng, cause: None, None,
                          {"kind": "stub", "scene": self.scene or uuid.uuid4().hex[:8]})


def test_workers_worlds_go_through_the_saved_settings_check(setup, ray_local, tmp_path):
    from tether.play.parallel import ParallelPlayLoop

    demos, lib = setup
    with pytest.raises(ConfigError, match="worker 1 has another world than worker 0: scene: "):
        ParallelPlayLoop(StubWorlds(), _config(tmp_path / "a", demos, lib, 1), workers=2)
    check_or_save(_config(tmp_path / "b", demos, lib, 1), {"kind": "stub", "scene": "s1"})
    with pytest.raises(ConfigError, match=r"top_k: 3 -> 2"):
        ParallelPlayLoop(StubWorlds("s1"), _config(tmp_path / "b", demos, lib, 1, top_k=2), workers=2)
    with pytest.raises(ConfigError, match=r"world: .*'s1'.* -> .*'s2'"):
        ParallelPlayLoop(StubWorlds("s2"), _config(tmp_path / "b", demos, lib, 1), workers=2)
