"""The ten kitchen skills: a one-line description (used for lookup), the tool it needs, the skills
assumed done before it when it is practised on its own, its time limit, and its success check
computed from sim state."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim import scene
from sim.kitchen import HALF_HEIGHT, Kitchen

PLACE_TOLERANCE = 0.018  # m between a placed item's centre and the sandwich's axis
REST_TOLERANCE = 0.006  # m between an item's bottom and the top of what it should rest on
BUTTER_REQUIRED = 0.8  # fraction of the bread's top
PEPPER_REQUIRED = 12  # particles on the sandwich
CUT_REQUIRED = 0.95  # fraction of the block's height
PRESS_REQUIRED = 1.0  # seconds


@dataclass(frozen=True)
class Skill:
    """A kitchen skill."""

    name: str
    description: str
    success: Callable[[Kitchen], bool]
    progress: Callable[[Kitchen], float]
    preconditions: tuple[str, ...] = ()
    optional: tuple[str, ...] = ()
    """Skills that may or may not have been done before this one in a task (butter under the lettuce,
    or not): when the skill is practised on its own, each is done or not by the scene seed's coin, so
    that demonstrations and evaluations cover the scenes the skill meets inside tasks."""
    tool: str | None = None
    max_steps: int = 300

    def scene_preconditions(self, seed: int) -> tuple[str, ...]:
        """The preconditions of the practice scene of `seed`: the required ones and a coin-flipped
        subset of the optional ones, in the kitchen's skill order (the stacking order)."""
        rng = np.random.default_rng([seed, 1])  # a stream of its own: the layout's draws stay as they were
        chosen = set(self.preconditions) | {s for s in self.optional if rng.random() < 0.5}
        return tuple(s for s in SKILLS if s in chosen)


def _upright(kitchen: Kitchen, name: str) -> bool:
    return bool(kitchen.body_rotation(name)[2, 2] > 0.95)


def _rests_on_stack(kitchen: Kitchen, item: str, below: tuple[str, ...]) -> bool:
    """`item` lies released, level and centred on the sandwich, directly on the highest of `below`."""
    pos = kitchen.object_pose(item)[0]
    axis = kitchen.object_pose("bread_bottom")[0] if item != "bread_bottom" else kitchen.plate_center()
    support = [b for b in below if b == "plate" or kitchen.on_plate(b)]
    if not support:
        return False
    tops = {b: (kitchen.plate_center()[2] + scene.PLATE[1] if b == "plate"
                else kitchen.object_pose(b)[0][2] + HALF_HEIGHT[b]) for b in support}
    top = max(tops.values())
    return bool(
        np.linalg.norm(pos[:2] - axis[:2]) < PLACE_TOLERANCE
        and abs(pos[2] - HALF_HEIGHT[item] - top) < REST_TOLERANCE
        and _upright(kitchen, item)
        and not kitchen.holding(item)
        and kitchen.object_speed(item) < 0.05
    )


def _place(item: str, below: tuple[str, ...]) -> tuple[Callable[[Kitchen], bool], Callable[[Kitchen], float]]:
    def success(k: Kitchen) -> bool:
        return _rests_on_stack(k, item, below) and (item == "bread_bottom" or k.on_plate("bread_bottom", 0.02))

    def progress(k: Kitchen) -> float:
        axis = k.object_pose("bread_bottom")[0] if item != "bread_bottom" else k.plate_center()
        dist = np.linalg.norm(k.object_pose(item)[0][:2] - axis[:2])
        return float(np.clip(1 - dist / 0.4, 0, 1))

    return success, progress


def _stack_intact(k: Kitchen) -> bool:
    return k.on_plate("bread_bottom", 0.02) and all(
        np.linalg.norm(k.object_pose(n)[0][:2] - k.object_pose("bread_bottom")[0][:2]) < 0.025
        for n in ("cheese_slice", "bread_top") if k.on_plate(n))


def _in_serving_area(k: Kitchen) -> bool:
    (sx, sy), (hx, hy) = scene.SERVING_AREA
    x, y = k.plate_center()[:2]
    return bool(abs(x - sx) < hx - 0.02 and abs(y - sy) < hy - 0.02)


def _push_progress(k: Kitchen) -> float:
    (sx, sy), _ = scene.SERVING_AREA
    return float(np.clip(1 - np.linalg.norm(k.plate_center()[:2] - (sx, sy)) / 0.3, 0, 1))


def _pressed(k: Kitchen) -> bool:
    top = k.object_pose("bread_top")[0]
    return bool(k.progress.press_time >= PRESS_REQUIRED and _stack_intact(k) and k.on_plate("bread_top")
                and np.linalg.norm(top[:2] - k.object_pose("bread_bottom")[0][:2]) < 0.02)


def _build() -> dict[str, Skill]:
    stack = ("plate", "bread_bottom", "cheese_slice", "lettuce", "tomato")
    skills = [
        Skill("place_bread", "put a slice of bread from the cutting board onto the plate",
              *_place("bread_bottom", ("plate",))),
        Skill("place_cheese", "put a slice of cheese on top of the bread",
              *_place("cheese_slice", ("bread_bottom",)), preconditions=("place_bread",),
              optional=("apply_butter",)),
        Skill("place_lettuce", "put a lettuce leaf on the sandwich",
              *_place("lettuce", ("bread_bottom", "cheese_slice")), preconditions=("place_bread",),
              optional=("apply_butter", "place_cheese")),
        Skill("place_tomato", "put a tomato slice on the sandwich",
              *_place("tomato", ("bread_bottom", "cheese_slice", "lettuce")),
              preconditions=("place_bread", "place_lettuce"), optional=("apply_butter", "place_cheese")),
        Skill("place_top_bread", "close the sandwich with the second slice of bread",
              *_place("bread_top", stack), preconditions=("place_bread",),
              optional=("apply_butter", "place_cheese", "place_lettuce")),
        Skill("apply_butter", "spread butter on the bread with the spatula",
              lambda k: bool(k.progress.butter.mean() >= BUTTER_REQUIRED and k.on_plate("bread_bottom", 0.02)),
              lambda k: float(k.progress.butter.mean()),
              preconditions=("place_bread",), tool="spatula", max_steps=320),
        Skill("pour_pepper", "shake pepper from the shaker over the sandwich",
              lambda k: k.pepper_on_sandwich() >= PEPPER_REQUIRED,
              lambda k: min(1.0, k.pepper_on_sandwich() / PEPPER_REQUIRED),
              preconditions=("place_bread", "place_lettuce", "place_tomato"), tool="shaker", max_steps=300),
        Skill("slice_cheese", "cut the block of cheese with the knife using a sawing motion",
              lambda k: bool(k.progress.cut_depth >= CUT_REQUIRED),
              lambda k: float(k.progress.cut_depth), tool="knife", max_steps=320),
        Skill("push_plate", "slide the plate with the sandwich into the serving area",
              lambda k: _in_serving_area(k) and _stack_intact(k) and not k.holding("plate"),
              _push_progress, preconditions=("place_bread", "place_cheese", "place_top_bread"), max_steps=300),
        Skill("press_sandwich", "press the closed sandwich down flat with the spatula",
              _pressed, lambda k: min(1.0, k.progress.press_time / PRESS_REQUIRED),
              preconditions=("place_bread", "place_cheese", "place_top_bread"), tool="spatula", max_steps=240),
    ]
    return {s.name: s for s in skills}


SKILLS: dict[str, Skill] = _build()


class UnknownSkillError(KeyError):
    """A skill name that is not one of the kitchen's skills."""

    def __str__(self) -> str:
        return str(self.args[0])


def get_skill(name: str) -> Skill:
    """The skill called `name`, or an error that lists the known skills."""
    try:
        return SKILLS[name]
    except KeyError:
        raise UnknownSkillError(f"unknown skill {name!r}; known skills: {', '.join(SKILLS)}") from None
