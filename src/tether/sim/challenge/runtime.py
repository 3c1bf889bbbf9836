"""Challenge state that lives in the running simulation: the door's angle, the board's marks.

A mark is erased by sustained contact: after every control step, if the sponge presses on the
board (summed normal force above ``min_force``), each mark under the sponge's footprint gains the
step's duration; once it has ``erase_seconds`` it is erased and turns invisible, so the cameras see
the board clean where it was wiped. The marks' layout is part of a scene reset.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from tether.sim.challenge.config import ChallengeConfig, WipeConfig
from tether.sim.challenge.scene import HINGE_JOINT, MARK_PREFIX, free_bodies

if TYPE_CHECKING:
    from tether.sim.world import SimWorld


def sample_marks(rng: np.random.Generator, c: WipeConfig) -> NDArray[np.float64]:
    """(marks, 2) board-frame positions: ``strokes`` straight dotted strokes in the marked area."""
    per = np.full(c.strokes, c.marks // c.strokes)
    per[: c.marks % c.strokes] += 1
    half = np.array(c.mark_area) / 2
    out = []
    for n in per:
        centre = rng.uniform(-half * 0.6, half * 0.6)
        a = rng.uniform(0, np.pi)
        d = np.array([np.cos(a), np.sin(a)])
        for k in range(int(n)):
            p = centre + d * (k - (n - 1) / 2) * c.mark_spacing + rng.normal(0, 0.0015, 2)
            out.append(np.clip(p, -half, half))
    return np.array(out)


class ChallengeRuntime:
    """Per-world challenge state; :class:`SimWorld` calls ``reset`` and ``after_step``."""

    def __init__(self, world: SimWorld, part: ChallengeConfig) -> None:
        self.world = world
        self.part = part
        self.bodies = free_bodies(part)
        m = world.model
        self._hinge = m.joint(HINGE_JOINT).qposadr[0] if part.task == "open-cabinet" else None
        self.wipe: WipeConfig | None = part.fixtures if isinstance(part.fixtures, WipeConfig) else None
        if self.wipe is not None:
            self._marks = np.array([m.geom(f"{MARK_PREFIX}{i}").id for i in range(self.wipe.marks)])
            self._sponge = m.geom("sponge_geom").id
            self._board = m.geom("board_geom").id
            self._alpha = m.geom_rgba[self._marks, 3].copy()
            self.contact_time = np.zeros(self.wipe.marks)
            self.layout = np.zeros((self.wipe.marks, 2))
            self.max_force = 0.0

    # --- door ------------------------------------------------------------------------------------

    def door_angle(self) -> float:
        """The cabinet door's opening (rad, 0 closed)."""
        if self._hinge is None:
            raise ValueError("this scene has no cabinet door")
        return float(self.world.data.qpos[self._hinge])

    # --- marks -----------------------------------------------------------------------------------

    def set_marks(self, layout: NDArray[np.float64]) -> None:
        """Put the marks at board-frame ``layout`` (marks, 2); they show again on the next reset."""
        assert self.wipe is not None
        self.layout = np.asarray(layout, float).reshape(self.wipe.marks, 2)
        self.world.model.geom_pos[self._marks, :2] = self.layout

    @property
    def erased(self) -> NDArray[np.bool_]:
        assert self.wipe is not None
        return self.contact_time >= self.wipe.erase_seconds

    def reset(self) -> None:
        """Every mark back on the board, no contact time yet."""
        if self.wipe is None:
            return
        self.contact_time[:] = 0.0
        self.max_force = 0.0
        self.world.model.geom_rgba[self._marks, 3] = self._alpha

    def pressing_force(self) -> float:
        """Summed normal force (N) between the sponge and the board now."""
        d, m = self.world.data, self.world.model
        total = 0.0
        f6 = np.zeros(6)
        pair = {self._sponge, self._board}
        for i in range(d.ncon):
            c = d.contact[i]
            if {c.geom1, c.geom2} == pair:
                mujoco.mj_contactForce(m, d, i, f6)
                total += abs(float(f6[0]))
        return total

    def marks_under_sponge(self) -> NDArray[np.bool_]:
        """Marks inside the sponge's footprint with the sponge's bottom face at the board."""
        assert self.wipe is not None
        d = self.world.data
        c = d.geom_xpos[self._sponge]
        R = d.geom_xmat[self._sponge].reshape(3, 3)
        local = (d.geom_xpos[self._marks] - c) @ R
        hx, hy, hz = np.array(self.wipe.sponge_size) / 2
        return (np.abs(local[:, 0]) <= hx) & (np.abs(local[:, 1]) <= hy) & (np.abs(local[:, 2] + hz) < 0.008)

    def after_step(self, dt: float) -> None:
        if self.wipe is None:
            return
        force = self.pressing_force()
        self.max_force = max(self.max_force, force)
        if force < self.wipe.min_force:
            return
        before = self.erased
        self.contact_time[self.marks_under_sponge()] += dt
        newly = self.erased & ~before
        if newly.any():
            self.world.model.geom_rgba[self._marks[newly], 3] = 0.0
