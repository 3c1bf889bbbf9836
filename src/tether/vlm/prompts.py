"""Prompts for the play planner and the success evaluator (the project's own wording).

They follow the structure of the paper's appendix: the planner sees the scene, a lettered list of
the available actions and a target, and answers with JSON (scene description plus an ordered plan
ending in the target, undoing the target first if it is already achieved); the evaluator sees the
first and last frames of every camera and answers with JSON ``{"reasoning", "completed"}``.
The replies are checked by :mod:`tether.vlm.parsing`, so the key names here must match it.
"""

from __future__ import annotations

from collections.abc import Sequence
from string import ascii_uppercase

from tether.tasks import TaskSpec

PLAN_KEYS = ("scene_description", "actions")
ACTION_KEYS = ("action", "letter", "reason")
VERDICT_KEYS = ("reasoning", "completed")

_CAMERA_NOTES = {
    "left": "static, looking at the scene from the left",
    "right": "static, looking at the scene from the right",
    "wrist": "mounted on the robot's hand, so it moves with the arm",
}


def letters(tasks: Sequence[TaskSpec]) -> dict[str, str]:
    """Letter ("A", "B", ...) -> task name, in the order the tasks are offered."""
    if len(tasks) > len(ascii_uppercase):
        raise ValueError(f"at most {len(ascii_uppercase)} actions can be lettered, got {len(tasks)}")
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"task names offered to the planner repeat: {names}")
    return {ascii_uppercase[i]: t.name for i, t in enumerate(tasks)}


def camera_label(camera: str) -> str:
    """A human phrase for a camera, e.g. "left camera (static, ...)"; unknown names pass through."""
    note = _CAMERA_NOTES.get(camera)
    return f"{camera} camera ({note})" if note else f"{camera} camera"


def planner_prompt(target: str, tasks: Sequence[TaskSpec], cameras: Sequence[str]) -> str:
    """The planning question for ``target`` (a task name among ``tasks``), seen by ``cameras``."""
    by_name = {t.name: t for t in tasks}
    if target not in by_name:
        raise ValueError(f"target {target!r} is not among the offered tasks ({', '.join(by_name)})")
    lettered = letters(tasks)
    target_letter = next(k for k, v in lettered.items() if v == target)
    action_lines = "\n".join(f"{k}. {by_name[v].instruction}" for k, v in lettered.items())
    views = ", ".join(camera_label(c) for c in cameras) or "no cameras"
    example = (
        '{\n  "scene_description": "<what is where in the scene right now>",\n'
        '  "actions": [\n'
        '    {"action": "<the action\'s text, as listed>", "letter": "<its letter>", '
        '"reason": "<why this step comes here>"},\n'
        "    ...\n  ]\n}"
    )
    return f"""You are planning for a one-armed robot that practises pick-and-place skills on its own, \
with no person resetting the scene between attempts. The images show the scene as it is now, from \
these views: {views}.

The robot can carry out only these actions, each a complete skill:
{action_lines}

Target action: {target_letter}. {by_name[target].instruction}

Write a plan: an ordered list of actions from the list above that ends with the target action \
({target_letter}). The robot will carry out the first action of your plan, look again and plan anew, \
so the first action must be possible in the scene exactly as the images show it.
Rules:
- Use only the listed actions; give each one's letter and its text as listed.
- Each action must be possible in the state the previous actions leave behind (the object it picks up \
must be where the action says, and the place it puts it must be free to use).
- If the images show that the target action's result already holds, first add the action that undoes \
it, so that the target action can then be carried out for real.
- The final action must be the target action ({target_letter}). Keep the plan as short as you can.

Reply with one JSON object only, in this form:
{example}
"""


def verdict_image_labels(before: Sequence[str], after: Sequence[str]) -> list[str]:
    """Labels for the images in the order they are sent: all "before" views, then all "after" views."""
    return [f"BEFORE - {camera_label(c)}" for c in before] + [f"AFTER - {camera_label(c)}" for c in after]


def evaluator_prompt(task: TaskSpec, labels: Sequence[str]) -> str:
    """The success question for ``task``, given the labels of the images sent with it (in order)."""
    listing = "\n".join(f"Image {i + 1}: {label}" for i, label in enumerate(labels))
    n_before = sum(label.startswith("BEFORE") for label in labels)
    n_after = len(labels) - n_before
    return f"""You are checking whether a robot arm carried out a manipulation task.

Task: "{task.instruction}"

There are {len(labels)} images, each preceded by its label:
{listing}
The {n_before} BEFORE images were taken when the attempt began; the {n_after} AFTER images were taken \
just now, when it ended. Static cameras keep their viewpoint; the wrist camera moves with the hand, so \
its view can change even when nothing else did.

Compare the scene before and after and decide whether the robot completed the task "{task.instruction}".
Count it as completed only if all of these hold:
- the object named in the task ended up where the task says, resting there and released by the gripper;
- no other object was disturbed: nothing else was moved to a different place, knocked over, or dropped.
If the images leave you unsure, answer false.

Think it through step by step, then reply with one JSON object only, in this form:
{{"reasoning": "<your step-by-step comparison>", "completed": true or false}}
"""
