"""`colada probe`: where a pick-and-place skill's fingers close, relative to the item, over evaluation
rollouts of the policy's own actions. A grasp beside the item is a position error of the policy; a grasp
on the item that still fails is something else (the carry, the placement). Beside each closed-loop grasp
stands the grasp the policy plans from the scripted expert's states in the same scene, which tells a
wrong mapping from the scene apart from the policy's own states leading it off. README's "Where it fails
now" and session 9's account were measured this way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.evaluate import EVAL_SEED, controller_env, rollout
from sim.env import KitchenEnv
from sim.experts import PLACE_ITEMS, make_expert
from sim.scene import ARM_JOINTS, GRIPPER_MAX

CLOSED_BELOW = GRIPPER_MAX / 2  # a commanded opening below this is the grasp
GRIPPER = len(ARM_JOINTS)  # the action's gripper opening follows the joint targets


@dataclass(frozen=True)
class GraspProbe:
    """One rollout: its outcome and, when the policy closed the fingers, the TCP's offset from the item's
    centre at that step (mm, world frame). `planned_mm`: where the policy plans that grasp when it is fed
    the scripted expert's own states in the same scene instead of its own (`planned_grasp`)."""

    seed: int
    success: bool
    step: int | None
    offset_mm: tuple[float, float, float] | None
    planned_mm: tuple[float, float, float] | None = None

    @property
    def beside_mm(self) -> float | None:
        """Horizontal distance of the TCP from the item's centre when the fingers closed."""
        return None if self.offset_mm is None else float(np.hypot(*self.offset_mm[:2]))

    @property
    def planned_beside_mm(self) -> float | None:
        """Horizontal distance of the planned grasp (from the expert's states) from the item's centre."""
        return None if self.planned_mm is None else float(np.hypot(*self.planned_mm[:2]))


def _offset_mm(position: np.ndarray, env: KitchenEnv, item: str) -> tuple[float, float, float]:
    return tuple(float(v) for v in (position - env.kitchen.object_pose(item)[0]) * 1000)


def planned_grasp(controller, skill: str, seed: int, env: KitchenEnv) -> tuple[float, float, float] | None:
    """The scene's grasp as the policy plans it open loop: the scripted expert drives the arm, and at the
    expert's grasp step g the TCP of the joint targets the policy planned for step g, from the expert's
    state as early as its chunk reaches (g - chunk + 1, or the start), minus the item's centre (mm).

    This separates the two ways a grasp can miss. Near the item while the closed-loop grasp is beside it:
    the policy maps the scene to the right place, and its own states, which no demonstration showed, lead
    it off (compounding error). Beside the item too: the mapping itself is wrong. None for a controller
    that cannot plan (no `plan`)."""
    if not hasattr(controller, "plan"):
        return None
    obs, _ = env.reset(seed=seed, options={"skill": skill})
    controller.reset(skill)
    expert = make_expert(skill, env.kitchen, seed=seed)
    chunks = []
    for _ in range(env.skill.max_steps):
        chunks.append(controller.plan(obs))
        action = expert.act()
        if action[GRIPPER] < CLOSED_BELOW:
            step = len(chunks) - 1
            lead = min(step, len(chunks[0]) - 1)
            target = chunks[step - lead][lead]
            return _offset_mm(env.kitchen.tcp_position_at(target), env, PLACE_ITEMS[skill])
        obs, *_ = env.step(action)
    return None


def probe_grasps(controller, skill: str, episodes: int = 20, seed: int = EVAL_SEED,
                 env: KitchenEnv | None = None) -> list[GraspProbe]:
    """`episodes` rollouts of a pick-and-place `skill` from seeds `seed`, `seed + 1`, ..., each with
    where the fingers first closed and where the policy plans the grasp from the expert's states.
    `env`: the kitchen to use (a controller bound to one passes it)."""
    if skill not in PLACE_ITEMS:
        raise ValueError(f"probe measures the grasp of pick-and-place skills ({', '.join(PLACE_ITEMS)}), "
                         f"not {skill!r}")
    item = PLACE_ITEMS[skill]
    env = env or controller_env(controller, skill)
    probes = []
    for i in range(episodes):
        planned = planned_grasp(controller, skill, seed + i, env)
        grasp: dict = {"steps": 0}

        def on_step(obs, action, info) -> None:
            grasp["steps"] += 1
            if "offset" not in grasp and action[GRIPPER] < CLOSED_BELOW:
                grasp.update(step=grasp["steps"], offset=_offset_mm(env.kitchen.ee_pose()[0], env, item))

        ok, _ = rollout(env, controller, skill, seed + i, on_step=on_step)
        probes.append(GraspProbe(seed + i, ok, grasp.get("step"), grasp.get("offset"), planned))
    return probes


def probe_summary(skill: str, probes: list[GraspProbe]) -> str:
    """One line: successes, how far beside the item the fingers closed in successes and failures, and how
    far beside it the grasps planned from the expert's states were."""
    def spread(rows: list[GraspProbe]) -> str:
        beside = [p.beside_mm for p in rows if p.beside_mm is not None]
        never = len(rows) - len(beside)
        text = f"{min(beside):.0f}-{max(beside):.0f} mm" if beside else "-"
        return text + (f" ({never} never closed)" if never else "")

    wins = [p for p in probes if p.success]
    losses = [p for p in probes if not p.success]
    line = (f"{skill}: {len(wins)}/{len(probes)}; fingers closed {spread(wins)} beside the item's centre in "
            f"successes, {spread(losses)} in failures")
    planned = [p.planned_beside_mm for p in probes if p.planned_beside_mm is not None]
    if planned:
        line += f"; planned from the expert's states {min(planned):.0f}-{max(planned):.0f} mm beside it"
    return line
