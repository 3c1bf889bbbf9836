"""How SimWorkers.cell_trials hands out the trials of many cells, on a stand-in pool (no Ray):
a worker keeps to one cell, a free worker takes a cell nobody works on, and at the end free
workers help with what is left. Fast and deterministic: jobs finish in the order they started."""

from collections import deque
from itertools import pairwise

from tether.sim.workers import SimWorkers


class _Pool:
    """ActorPool's scheduling surface: jobs run instantly and finish first-in, first-out."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.busy: deque[tuple[object, int, tuple]] = deque()
        self.log: list[tuple[int, object, int]] = []  # (actor, cell, trial) in submission order

    def idle(self) -> list[int]:
        taken = {a for _, a, _ in self.busy}
        return [a for a in range(self.n) if a not in taken]

    @property
    def running(self) -> int:
        return len(self.busy)

    def submit(self, tag, method, cell, seed, trial, actor):
        self.log.append((actor, cell, trial))
        self.busy.append((tag, actor, (trial, (f"{cell}/{trial}", None))))
        return actor

    def next(self):
        return self.busy.popleft()

    def drain(self) -> None:
        self.busy.clear()


def _run(cells: list[str], trials: int, workers: int):
    w = SimWorkers.__new__(SimWorkers)
    w.pool = _Pool(workers)
    out = list(w.cell_trials([(c, 0, trials) for c in cells]))
    return out, w.pool.log


def test_every_trial_of_every_cell_comes_back_once():
    out, _ = _run(["a", "b", "c"], 4, 2)
    assert sorted((j, t) for j, t, _, _ in out) == [(j, t) for j in range(3) for t in range(4)]
    assert all(res[0] == f"{'abc'[j]}/{t}" for j, t, res, _ in out)


def test_a_worker_keeps_to_its_cell_while_there_are_cells_for_everyone():
    _, log = _run(["a", "b", "c", "d"], 5, 2)
    cells_of = {a: [c for actor, c, _ in log if actor == a] for a in range(2)}
    # each worker runs whole cells one after another: it switches cells at most once per cell
    for seq in cells_of.values():
        switches = sum(x != y for x, y in pairwise(seq))
        assert switches == len(set(seq)) - 1
    assert set(cells_of[0]).isdisjoint(cells_of[1])


def test_free_workers_help_with_the_last_cell():
    _, log = _run(["a"], 6, 3)
    assert {actor for actor, _, _ in log} == {0, 1, 2}  # one cell, three workers: all help
    assert sorted(t for _, _, t in log) == list(range(6))
