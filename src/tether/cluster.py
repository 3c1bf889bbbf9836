"""Ray, for running many worlds at once: connecting to a cluster, and a pool of actors.

Ray is optional (``pip install 'tether[ray]'``) and imported only when ``--workers`` or
``--address`` asks for it. With no address a local Ray instance is started inside this process;
``auto`` joins the cluster this machine belongs to (``ray start --head`` / ``--address``), and
``ray://host:10001`` one reached through Ray Client. Each actor is one process with its own world:
worlds are not thread-safe and rendering and physics are single-threaded, so one per CPU.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tether.errors import TetherError

# what a worker process needs from the driver's environment (headless rendering)
_ENV_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "EGL_DEVICE_ID")
# a local object store sized for the episodes in flight: they travel encoded (tether.data.encoded,
# about 10 MB a play attempt; its raw frames would be about 200 MB), with room for pictured rollouts
OBJECT_STORE_BYTES_PER_WORKER = 512 * 1024**2


class WorkersError(TetherError):
    """Ray is missing, unreachable, or every worker of a pool died."""


def require_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise WorkersError("--workers and --address need Ray: pip install 'tether[ray]'") from exc
    return ray


def connect(address: str | None = None, *, workers: int = 1) -> None:
    """Join Ray at ``address`` (``auto``, ``ray://host:port``, ``host:port``), or start it here."""
    ray = require_ray()
    if ray.is_initialized():
        return
    env = {k: os.environ[k] for k in _ENV_VARS if k in os.environ}
    try:
        if address is None:
            # a new local instance (never another process's): its workers inherit this environment
            ray.init(address="local", num_cpus=max(os.cpu_count() or 1, workers), include_dashboard=False,
                     object_store_memory=max(2, workers) * OBJECT_STORE_BYTES_PER_WORKER,
                     configure_logging=False)
        else:
            ray.init(address=address, runtime_env={"env_vars": env} if env else None,
                     configure_logging=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise WorkersError(f"cannot connect to Ray at {address or 'a new local instance'}: {exc}") from exc


def one_core() -> None:
    """Keep a worker process to its one core: software rendering (Mesa's llvmpipe, which EGL falls
    back to without a GPU) and OpenCV otherwise start a thread per core in every worker. Call it
    before the first render; an LP_NUM_THREADS set in the environment wins."""
    import cv2

    os.environ.setdefault("LP_NUM_THREADS", "1")
    cv2.setNumThreads(1)


def cpu_seconds() -> float:
    """CPU seconds (user + system) of this process and its finished children (ffmpeg, ...)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _cpu_outside_session(sid: int) -> dict[tuple[int, int], float] | None:
    """CPU seconds so far of every live process outside session ``sid``, keyed by (pid, start
    time) so that a reused pid is a new process; kernel threads are left out. None without /proc."""
    proc = Path("/proc")
    if not (proc / "self" / "stat").exists():
        return None
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[tuple[int, int], float] = {}
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # the process ended while we looked
            continue
        f = stat[stat.rindex(")") + 2:].split()  # fields from the state on (the name may hold spaces)
        pid, ppid, session = int(entry.name), int(f[1]), int(f[3])
        if session == sid or pid == 2 or ppid == 2:
            continue
        out[(pid, int(f[19]))] = (int(f[11]) + int(f[12])) / tick
    return out


def steal_seconds(stat: str | None = None) -> float | None:
    """CPU seconds the hypervisor has given to other guests since boot, summed over the cores (the
    ``steal`` column of /proc/stat's ``cpu`` line); None where the kernel does not report it."""
    if stat is None:
        try:
            stat = Path("/proc/stat").read_text()
        except OSError:
            return None
    line = next((ln for ln in stat.splitlines() if ln.startswith("cpu ")), None)
    fields = line.split()[1:] if line else []
    if len(fields) < 8:
        return None
    return int(fields[7]) / os.sysconf("SC_CLK_TCK")


class ForeignLoad:
    """CPU time that processes outside this one's session spend from now on: someone else's work on
    the machine, which makes a timing not an idle-machine measurement. On a virtual machine the
    host's other guests take CPU time too (steal time): :meth:`steal_s`.

    Everything a run starts (Ray's raylet and workers, ffmpeg, subprocesses) stays in the session
    of the process that made this, so the load average, which counts the run's own threads, is not
    needed to tell the two apart. Processes that both start and end between the two readings are
    missed; a run started from an interactive shell shares that shell's session.
    """

    def __init__(self) -> None:
        self._sid = os.getsid(0)
        self._start = _cpu_outside_session(self._sid)
        self._steal = steal_seconds()

    def cpu_s(self) -> float | None:
        """CPU seconds spent outside the session since construction (None where /proc is missing)."""
        now = _cpu_outside_session(self._sid)
        if now is None or self._start is None:
            return None
        return sum(max(0.0, cpu - self._start.get(key, 0.0)) for key, cpu in now.items())

    def steal_s(self) -> float | None:
        """CPU seconds the hypervisor gave to other guests since construction, over all cores."""
        now = steal_seconds()
        return None if now is None or self._steal is None else max(0.0, now - self._steal)


def unwrap(exc: BaseException) -> BaseException:
    """A worker's own error (a clear TetherError) instead of Ray's wrapper around it."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, TetherError) else exc


@dataclass
class _Job:
    tag: Any
    method: str
    args: tuple[Any, ...]


class ActorPool:
    """``len(args)`` actors of ``cls`` (actor i built with ``args[i]``), one job each at a time.

    :meth:`submit` hands a job to an idle actor (or a chosen one), :meth:`next` returns jobs as
    they finish, :meth:`imap` does both for a list of jobs. With ``retry``, the job of an actor
    that died goes to another one; without, :meth:`next` raises :class:`WorkerLostError`.
    """

    def __init__(self, cls: type, args: Sequence[tuple[Any, ...]], *, address: str | None = None,
                 num_cpus: float = 1.0, retry: bool = True) -> None:
        if not args:
            raise WorkersError("a pool needs at least one worker")
        connect(address, workers=len(args))
        self._ray = require_ray()
        remote = self._ray.remote(num_cpus=num_cpus, max_restarts=0)(cls)
        self.actors = [remote.remote(*a) for a in args]
        self.alive = [True] * len(self.actors)
        self.retry = retry
        self._busy: dict[Any, tuple[int, _Job]] = {}  # object ref -> (actor, job)
        self._queued: deque[_Job] = deque()  # retries waiting for an idle actor

    def __len__(self) -> int:
        return len(self.actors)

    def call_all(self, method: str, *args: Any) -> list[Any]:
        """``method(*args)`` on every live actor, in actor order (set-up, describing worlds)."""
        refs = [getattr(a, method).remote(*args) for a, ok in zip(self.actors, self.alive, strict=True) if ok]
        return self.get(refs)

    def call(self, actor: int, method: str, *args: Any) -> Any:
        return self.get([getattr(self.actors[actor], method).remote(*args)])[0]

    def get(self, refs: list[Any]) -> list[Any]:
        try:
            return self._ray.get(refs)
        except self._ray.exceptions.RayTaskError as exc:
            raise unwrap(exc) from None

    def idle(self) -> list[int]:
        busy = {a for a, _ in self._busy.values()}
        return [i for i, ok in enumerate(self.alive) if ok and i not in busy]

    @property
    def running(self) -> int:
        return len(self._busy) + len(self._queued)

    def submit(self, tag: Any, method: str, *args: Any, actor: int | None = None) -> int:
        """Start ``method(*args)`` on ``actor`` (an idle one by default); returns the actor."""
        if actor is None:
            free = self.idle()
            if not free:
                raise WorkersError("no idle worker to submit to")
            actor = free[0]
        job = _Job(tag, method, args)
        self._busy[getattr(self.actors[actor], method).remote(*args)] = (actor, job)
        return actor

    def next(self) -> tuple[Any, int, Any]:
        """(tag, actor, result) of the next job to finish."""
        ray = self._ray
        while True:
            while self._queued and self.idle():
                job = self._queued.popleft()
                self.submit(job.tag, job.method, *job.args)
            if not self._busy:
                raise WorkersError("no job is running")
            [ref], _ = ray.wait(list(self._busy), num_returns=1)
            actor, job = self._busy.pop(ref)
            try:
                return job.tag, actor, ray.get(ref)
            except ray.exceptions.RayTaskError as exc:
                raise unwrap(exc) from None
            except ray.exceptions.RayActorError as exc:
                self.alive[actor] = False
                if not any(self.alive):
                    raise WorkersError(f"every worker died; the last: {exc}") from exc
                if not self.retry:
                    raise WorkerLostError(job.tag, actor, exc) from exc
                self._queued.append(job)

    def imap(self, method: str, jobs: Iterable[tuple[Any, ...]]) -> Iterator[tuple[int, Any]]:
        """(job index, result) for every job, in the order they finish. Left early (an error, a
        ``break``), it waits for its jobs still running, so the pool is clean for the next call."""
        todo = iter(enumerate(jobs))
        exhausted = False
        try:
            while True:
                while not exhausted and self.idle() and not self._queued:
                    item = next(todo, None)
                    if item is None:
                        exhausted = True
                        break
                    self.submit(item[0], method, *item[1])
                if not self.running:
                    return
                tag, _, result = self.next()
                yield tag, result
        finally:
            self.drain()

    def drain(self) -> None:
        """Wait for the jobs still running and forget them (their results are not wanted)."""
        self._queued.clear()
        refs = list(self._busy)
        if refs:
            self._ray.wait(refs, num_returns=len(refs))
        self._busy.clear()

    def close(self) -> None:
        """Kill the actors (a job still running dies with its actor)."""
        self._busy.clear()
        self._queued.clear()
        for a in self.actors:
            self._ray.kill(a)
        self.alive = [False] * len(self.actors)

    def __enter__(self) -> ActorPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class WorkerLostError(WorkersError):
    """An actor died while running a job (its machine went away, it was killed)."""

    def __init__(self, tag: Any, actor: int, cause: BaseException) -> None:
        super().__init__(f"worker {actor} died running {tag!r}: {cause}")
        self.tag = tag
        self.actor = actor
