"""Teleoperated demonstrations: a SpaceMouse (``pyspacemouse``) or the keyboard moves the TCP, the
same 15 Hz action space (TCP pose + gripper) as every plan, recorded into a LeRobot v3 dataset.

Each input device turns what it reads into a :class:`Command` (a TCP twist in the robot base frame,
a gripper toggle, and episode keys); :class:`TeleopSession` integrates the twist into TCP targets
at the world's rate, keeps them in the workspace and sends them through the world's stream: a
Franka cell's is one controller session fed a target per tick (``FrankaWorld.stream``), any
other world's one ``execute`` per tick (the simulator). At the end of an episode the operator
marks it a success or a failure, or discards it; only kept episodes are appended (atomically).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tether.episode import Episode
from tether.rotations import axis_angle_quat, quat_multiply
from tether.world import Observation, Outcome, World, WorldError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    twist: FloatArray = field(default_factory=lambda: np.zeros(6))  # vx, vy, vz (m/s), wx, wy, wz (rad/s)
    toggle_gripper: bool = False
    end: str | None = None  # "success", "failure", "discard" or "quit"

    @property
    def moves(self) -> bool:
        """Whether the command asks the arm (or gripper) to do something."""
        return bool(self.toggle_gripper or np.any(self.twist != 0))


class TeleopInput(Protocol):
    def poll(self) -> Command: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class TeleopSpeeds:
    linear: float = 0.15  # m/s at full deflection / while a key is held
    angular: float = 0.8  # rad/s


# keyboard: position w/s (x), a/d (y), r/f (z); rotation i/k (about x), j/l (about y), u/o (yaw);
# space toggles the gripper; Enter = success, x = failure, Backspace/z = discard, Esc/q = quit
KEY_TWIST: dict[str, tuple[int, float]] = {
    "w": (0, 1),
    "s": (0, -1),
    "a": (1, 1),
    "d": (1, -1),
    "r": (2, 1),
    "f": (2, -1),
    "i": (3, 1),
    "k": (3, -1),
    "j": (4, 1),
    "l": (4, -1),
    "u": (5, 1),
    "o": (5, -1),
}
KEY_END = {
    "\r": "success",
    "\n": "success",
    "x": "failure",
    "\x7f": "discard",
    "z": "discard",
    "\x1b": "quit",
    "q": "quit",
}


def keys_command(keys: Iterable[str], speeds: TeleopSpeeds = TeleopSpeeds()) -> Command:
    """The command of the keys pressed during one tick."""
    twist = np.zeros(6)
    toggle, end = False, None
    for k in keys:
        if k in KEY_TWIST:
            axis, sign = KEY_TWIST[k]
            twist[axis] = sign * (speeds.linear if axis < 3 else speeds.angular)
        elif k == " ":
            toggle = not toggle
        elif k in KEY_END:
            end = KEY_END[k]
    return Command(twist, toggle, end)


class KeyboardInput:
    """Keys from a source (the terminal in raw mode by default, or a script in tests)."""

    def __init__(
        self, source: Callable[[], list[str]] | None = None, speeds: TeleopSpeeds = TeleopSpeeds()
    ) -> None:
        self._restore: Any = None
        if source is None:
            source = self._terminal()
        self._source = source
        self.speeds = speeds

    def _terminal(self) -> Callable[[], list[str]]:
        import select
        import sys
        import termios
        import tty

        fd = sys.stdin.fileno()
        old = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._restore = lambda: termios.tcsetattr(fd, termios.TCSADRAIN, old)

        def read() -> list[str]:
            keys = []
            while select.select([sys.stdin], [], [], 0)[0]:
                keys.append(sys.stdin.read(1))
            return keys

        return read

    def poll(self) -> Command:
        return keys_command(self._source(), self.speeds)

    def close(self) -> None:
        if self._restore is not None:
            self._restore()
            self._restore = None


def spacemouse_command(
    state: Any, previous_buttons: list[int], speeds: TeleopSpeeds = TeleopSpeeds(), deadband: float = 0.08
) -> Command:
    """A SpaceMouse state (pyspacemouse's ``SpaceMouseState``, axes in [-1, 1]) as a command:
    translation and rotation scaled to the speeds, left button toggles the gripper (on press),
    right button ends the episode as a success."""
    axes = np.array([state.x, state.y, state.z, state.roll, state.pitch, state.yaw], dtype=np.float64)
    axes[np.abs(axes) < deadband] = 0.0
    twist = np.r_[axes[:3] * speeds.linear, axes[3:] * speeds.angular]
    buttons = list(state.buttons)
    pressed = [
        b and not (previous_buttons[i] if i < len(previous_buttons) else 0) for i, b in enumerate(buttons)
    ]
    return Command(
        twist, bool(pressed[0]) if pressed else False, "success" if len(pressed) > 1 and pressed[1] else None
    )


class SpaceMouseInput:
    """A 3Dconnexion SpaceMouse through ``pyspacemouse`` (HID; no driver daemon needed)."""

    def __init__(self, speeds: TeleopSpeeds = TeleopSpeeds(), device: Any = None) -> None:
        if device is None:
            import pyspacemouse

            device = pyspacemouse.open()
            if not device:
                raise WorldError(
                    "no SpaceMouse found (is it plugged in and readable: udev rule for hidraw?)"
                )
        self._dev = device
        self.speeds = speeds
        self._buttons: list[int] = []

    def poll(self) -> Command:
        state = self._dev.read()
        cmd = spacemouse_command(state, self._buttons, self.speeds)
        self._buttons = list(state.buttons)
        return cmd

    def close(self) -> None:
        close = getattr(self._dev, "close", None)
        if close is not None:
            close()


def integrate(action: FloatArray, cmd: Command, dt: float, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The next 15 Hz action: the TCP moved by the twist for ``dt`` (kept in the box), gripper toggled."""
    out = action.copy()
    out[:3] = np.clip(action[:3] + cmd.twist[:3] * dt, lo, hi)
    w = cmd.twist[3:] * dt
    if np.linalg.norm(w) > 0:
        out[3:7] = quat_multiply(axis_angle_quat(w, float(np.linalg.norm(w))), action[3:7])  # base-frame turn
    if cmd.toggle_gripper:
        out[7] = 0.0 if action[7] >= 0.5 else 1.0
    return out


class ActionStream(Protocol):
    """A world's control path for one target per tick: ``send`` returns None while it runs and the
    reason once it stopped; ``close`` ends it. ``FrankaWorld.stream()`` gives one."""

    def send(self, action: FloatArray) -> str | None: ...

    def close(self) -> Outcome: ...


class ExecuteStream:
    """The stream of a world that has none of its own (the simulator): each tick one ``execute``
    of a single action, paced to the wall clock when ``realtime`` so a person can steer it."""

    def __init__(self, world: World, realtime: bool = True) -> None:
        self.world = world
        self.realtime = realtime
        self.reason: str | None = None
        self.steps = 0
        self.seconds = 0.0
        self._t0 = time.monotonic()

    def send(self, action: FloatArray) -> str | None:
        if self.reason is None:
            o = self.world.execute(np.asarray(action, float)[None])
            self.steps += o.steps
            self.seconds += o.seconds
            if o.aborted:
                self.reason = o.reason or "the world aborted the step"
            elif self.realtime:
                delay = self._t0 + self.steps / float(self.world.control_hz) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
        return self.reason

    def close(self) -> Outcome:
        return Outcome(None, self.steps, self.seconds, aborted=self.reason is not None, reason=self.reason)


def open_stream(world: World, realtime: bool = True) -> ActionStream:
    """The world's own stream when it has one (a controller that stays up between targets), else
    one ``execute`` per tick."""
    stream = getattr(world, "stream", None)
    return stream() if callable(stream) else ExecuteStream(world, realtime)


class EpisodeNotes(Protocol):
    """What a world adds to a teleoperated episode's metadata: told the first observation, asked
    at the end (the simulator adds its scene record and its own verdict, marked privileged)."""

    def start(self, observation: Observation) -> None: ...

    def finish(self, observation: Observation) -> dict[str, Any]: ...


@dataclass
class TeleopResult:
    kept: list[int] = field(default_factory=list)  # dataset indices
    discarded: int = 0
    successes: int = 0
    aborted: int = 0
    quit: bool = False


class TeleopSession:
    """Operator-driven episodes in any :class:`~tether.world.World`, through the world's stream.

    An episode starts at the operator's first motion (so waiting is not recorded) and ends with
    the operator's mark: success, failure, discard or quit. A stream that stops (a fault, a
    target refused) ends it too, kept as an aborted failure. Kept episodes are appended to the
    dataset (atomically); discarded ones leave no trace.
    """

    def __init__(
        self,
        world: World,
        device: TeleopInput,
        dataset: Any,
        task: str,
        instruction: str,
        *,
        max_steps: int = 15 * 120,
        view: Callable[[Observation, FloatArray], None] | None = None,
        metadata: dict[str, Any] | None = None,
        notes: EpisodeNotes | None = None,
        realtime: bool = True,
    ) -> None:
        self.world, self.device, self.dataset = world, device, dataset
        self.task, self.instruction = task, instruction
        self.max_steps = max_steps
        self.view = view
        self.metadata = dict(metadata or {})
        self.notes = notes
        self.realtime = realtime
        ws = world.workspace
        self._lo, self._hi = np.asarray(ws.minimum, float), np.asarray(ws.maximum, float)

    def _first_move(self) -> Command:
        """Poll until the operator moves (or ends the episode before it began)."""
        dt = 1.0 / float(self.world.control_hz)
        while True:
            cmd = self.device.poll()
            if cmd.end is not None or cmd.moves:
                return cmd
            if self.realtime:
                time.sleep(dt)

    def episode(self) -> tuple[Episode | None, str]:
        """Run one episode until the operator ends it; returns (episode or None, how it ended:
        success, failure, discard, quit or aborted)."""
        dt = 1.0 / float(self.world.control_hz)
        cmd = self._first_move()
        if cmd.end is not None:
            return None, "quit" if cmd.end == "quit" else "discard"
        obs = self.world.observe()
        if self.notes is not None:
            self.notes.start(obs)
        action = obs.robot.hold_action()
        frames: dict[str, list[NDArray[np.uint8]]] = {c: [] for c in obs.images}
        states, rows = [], []
        end, reason = "failure", None
        stream = open_stream(self.world, self.realtime)
        try:
            for step in range(self.max_steps):
                if step:
                    cmd = self.device.poll()
                if cmd.end is not None:
                    end = cmd.end
                    break
                action = integrate(action, cmd, dt, self._lo, self._hi)
                for c, img in obs.images.items():
                    frames[c].append(img)
                states.append(obs.robot.vector())
                rows.append(action.copy())
                reason = stream.send(action)
                obs = self.world.observe()
                if self.view is not None:
                    self.view(obs, action)
                if reason is not None:
                    end = "aborted"
                    break
        finally:
            outcome = stream.close()
        if end in ("discard", "quit"):
            return None, end
        for c, img in obs.images.items():
            frames[c].append(img)
        states.append(obs.robot.vector())
        rows.append(obs.robot.hold_action() if reason else action.copy())
        meta: dict[str, Any] = {
            **self.metadata,
            "source": "teleop",
            "device": type(self.device).__name__,
            "success_by": "operator",
            "aborted": outcome.aborted,
            "stream": {"steps": outcome.steps, "seconds": round(outcome.seconds, 3)},
        }
        if reason:
            meta["abort_reason"] = reason
        tracking = getattr(stream, "tracking", None)
        if tracking is not None:
            meta["tracking"] = tracking.summary()
        if self.notes is not None:
            meta.update(self.notes.finish(obs))
        ep = Episode(
            task=self.task,
            instruction=self.instruction,
            fps=round(float(self.world.control_hz)),
            frames={c: np.stack(v) for c, v in frames.items()},
            actions=np.array(rows),
            state=np.array(states),
            calibration=dict(obs.calibrations),
            success=end == "success",
            metadata=meta,
        )
        return ep, end

    def run(self, episodes: int, between: Callable[[int], None] | None = None) -> TeleopResult:
        """Up to ``episodes`` episodes (a quit ends early); ``between(k)`` runs after episode k
        (go home, reset the scene)."""
        res = TeleopResult()
        for k in range(episodes):
            ep, end = self.episode()
            if end == "quit":
                res.quit = True
                break
            if ep is None:
                res.discarded += 1
            else:
                res.kept.append(self.dataset.append(ep))
                res.successes += int(ep.success)
                res.aborted += int(end == "aborted")
            if between is not None and k + 1 < episodes:
                between(k)
        return res


SCRIPT_KEYS = {"space": " ", "enter": "\r", "backspace": "\x7f", "esc": "\x1b", "-": ""}


def parse_script(text: str) -> list[str]:
    """A key script: one line per tick, ``KEYS [xN]`` (N ticks). KEYS is single-character keys,
    or ``space``, ``enter``, ``backspace``, ``esc``, joined by ``+`` for several at once; ``-``
    is a tick with no key. ``#`` starts a comment. E.g. ``f x10`` / ``space`` / ``r+w x3`` / ``enter``."""
    ticks: list[str] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) > 2 or (len(parts) == 2 and not (parts[1].startswith("x") and parts[1][1:].isdigit())):
            raise ValueError(f"key script line {n}: expected 'KEYS [xN]', got {raw!r}")
        keys = ""
        for k in parts[0].split("+"):
            if k in SCRIPT_KEYS:
                keys += SCRIPT_KEYS[k]
            elif len(k) == 1:
                keys += k
            else:
                raise ValueError(f"key script line {n}: unknown key {k!r} (one character, or "
                                 f"{', '.join(SCRIPT_KEYS)})")
        ticks.extend([keys] * (int(parts[1][1:]) if len(parts) == 2 else 1))
    return ticks


def scripted_keys(script: Iterable[str]) -> Callable[[], list[str]]:
    """A key source replaying ``script`` (one string of keys per tick); once it runs out it
    presses q (quit), so a replay always ends."""
    it: Iterator[str] = iter(script)
    return lambda: list(next(it, "q"))
