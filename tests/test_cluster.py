"""The Ray actor pool: jobs come back as they finish, a dead worker's job goes to another, and a
worker's own error reaches the caller as itself."""

import os
import subprocess
import sys
import time

import pytest

from ray_helpers import start_local_ray
from tether.errors import TetherError

slow = pytest.mark.slow  # these start Ray (seconds; tens of seconds on a busy machine)


class Echo:
    def __init__(self, name: str) -> None:
        self.name = name

    def work(self, x: int, delay: float = 0.0) -> tuple[str, int]:
        time.sleep(delay)
        return self.name, x * x

    def die_on(self, x: int, bad: int) -> int:
        if x == bad:
            os._exit(1)  # the process goes away mid-job, as on a lost machine
        time.sleep(0.2)
        return x

    def die_once(self, x: int, bad: int, flag: str) -> int:
        if x == bad and not os.path.exists(flag):
            open(flag, "w").close()
            os._exit(1)
        time.sleep(0.2)
        return x

    def fail(self) -> None:
        raise TetherError("demos: no successful demos of task 'x'")


@pytest.fixture(scope="module")
def ray_local():
    start_local_ray()
    import ray.cloudpickle

    import test_cluster

    ray.cloudpickle.register_pickle_by_value(test_cluster)  # the workers cannot import tests/
    yield


@slow
def test_imap_returns_every_job_once_with_its_index(ray_local):
    from tether.cluster import ActorPool

    with ActorPool(Echo, [("a",), ("b",)]) as pool:
        got = dict(pool.imap("work", [(x, 0.3 if x == 0 else 0.0) for x in range(6)]))
        assert sorted(got) == list(range(6))
        assert {k: v[1] for k, v in got.items()} == {x: x * x for x in range(6)}
        assert {v[0] for v in got.values()} == {"a", "b"}  # both worked
        assert pool.call_all("work", 3) == [("a", 9), ("b", 9)]


@slow
def test_a_dead_workers_job_runs_on_another(ray_local, tmp_path):
    from tether.cluster import ActorPool

    flag = str(tmp_path / "died")
    with ActorPool(Echo, [("a",), ("b",)]) as pool:
        got = sorted(r for _, r in pool.imap("die_once", [(x, 2, flag) for x in range(5)]))
        assert got == [0, 1, 2, 3, 4]  # job 2 killed its worker, then ran on the other
        assert sum(pool.alive) == 1


@slow
def test_a_job_that_kills_its_worker_is_retried_elsewhere(ray_local):
    from tether.cluster import ActorPool, WorkersError

    with ActorPool(Echo, [("a",), ("b",)]) as pool:
        results = []
        with pytest.raises(WorkersError, match="every worker died"):
            for _, r in pool.imap("die_on", [(x, 2) for x in range(5)]):
                results.append(r)
        assert not any(pool.alive)  # job 2 killed the first worker, then (retried) the second
        assert 2 not in results


@slow
def test_a_workers_error_reaches_the_caller_as_itself(ray_local):
    from tether.cluster import ActorPool

    with ActorPool(Echo, [("a",)]) as pool:
        with pytest.raises(TetherError, match="no successful demos") as info:
            pool.call_all("fail")
        assert type(info.value) is TetherError


def test_without_ray_the_error_says_how_to_install_it(monkeypatch):
    import builtins

    from tether.cluster import WorkersError, require_ray

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(WorkersError, match=r"pip install 'tether\[ray\]'"):
        require_ray()


def _burner(seconds: float, *, new_session: bool) -> "subprocess.Popen[str]":
    """A child that burns ``seconds`` of CPU, says so, then waits to be killed."""
    code = ("import sys, time\n"
            f"t = time.process_time() + {seconds}\n"
            "while time.process_time() < t: pass\n"
            "print('done', flush=True)\n"
            "time.sleep(60)\n")
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            start_new_session=new_session)


@pytest.mark.parametrize("new_session", [True, False])
def test_foreign_load_sees_only_other_sessions(new_session: bool) -> None:
    from tether.cluster import ForeignLoad, _cpu_outside_session

    others = ForeignLoad()
    child = _burner(0.5, new_session=new_session)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "done"
        seen = _cpu_outside_session(os.getsid(0))
        spent = others.cpu_s()
    finally:
        child.kill()
        child.wait()
    assert seen is not None and spent is not None
    mine = [cpu for (pid, _start), cpu in seen.items() if pid == child.pid]
    if new_session:  # someone else's process: its half second counts
        assert len(mine) == 1 and mine[0] >= 0.4
        assert spent >= 0.4
    else:  # the run's own child is not someone else's load
        assert mine == []
    assert os.getpid() not in {pid for pid, _start in seen}


def test_steal_time_is_read_from_the_cpu_line() -> None:
    from tether.cluster import steal_seconds

    tick = os.sysconf("SC_CLK_TCK")
    stat = "cpu  10 0 5 100 1 0 2 250 0 0\ncpu0 5 0 2 50 0 0 1 125 0 0\n"
    assert steal_seconds(stat) == pytest.approx(250 / tick)
    assert steal_seconds("cpu  10 0 5 100\n") is None  # a kernel without the column
    assert steal_seconds("intr 1 2 3\n") is None
