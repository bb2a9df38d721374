"""`colada probe`: where a pick-and-place skill's fingers close, relative to the item, over evaluation
rollouts of the policy's own actions. A grasp beside the item is a position error of the policy; a grasp
on the item that still fails is something else (the carry, the placement). README's "Where it fails
now" was measured this way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.evaluate import EVAL_SEED, controller_env, rollout
from sim.env import KitchenEnv
from sim.experts import PLACE_ITEMS
from sim.scene import ARM_JOINTS, GRIPPER_MAX

CLOSED_BELOW = GRIPPER_MAX / 2  # a commanded opening below this is the grasp
GRIPPER = len(ARM_JOINTS)  # the action's gripper opening follows the joint targets


@dataclass(frozen=True)
class GraspProbe:
    """One rollout: its outcome and, when the policy closed the fingers, the TCP's offset from the item's
    centre at that step (mm, world frame)."""

    seed: int
    success: bool
    step: int | None
    offset_mm: tuple[float, float, float] | None

    @property
    def beside_mm(self) -> float | None:
        """Horizontal distance of the TCP from the item's centre when the fingers closed."""
        return None if self.offset_mm is None else float(np.hypot(*self.offset_mm[:2]))


def probe_grasps(controller, skill: str, episodes: int = 20, seed: int = EVAL_SEED,
                 env: KitchenEnv | None = None) -> list[GraspProbe]:
    """`episodes` rollouts of a pick-and-place `skill` from seeds `seed`, `seed + 1`, ..., each with
    where the fingers first closed. `env`: the kitchen to use (a controller bound to one passes it)."""
    if skill not in PLACE_ITEMS:
        raise ValueError(f"probe measures the grasp of pick-and-place skills ({', '.join(PLACE_ITEMS)}), "
                         f"not {skill!r}")
    item = PLACE_ITEMS[skill]
    env = env or controller_env(controller, skill)
    probes = []
    for i in range(episodes):
        grasp: dict = {"steps": 0}

        def on_step(obs, action, info) -> None:
            grasp["steps"] += 1
            if "offset" not in grasp and action[GRIPPER] < CLOSED_BELOW:
                offset = (env.kitchen.ee_pose()[0] - env.kitchen.object_pose(item)[0]) * 1000
                grasp.update(step=grasp["steps"], offset=tuple(float(v) for v in offset))

        ok, _ = rollout(env, controller, skill, seed + i, on_step=on_step)
        probes.append(GraspProbe(seed + i, ok, grasp.get("step"), grasp.get("offset")))
    return probes


def probe_summary(skill: str, probes: list[GraspProbe]) -> str:
    """One line: successes, and how far beside the item the fingers closed in successes and failures."""
    def spread(rows: list[GraspProbe]) -> str:
        beside = [p.beside_mm for p in rows if p.beside_mm is not None]
        never = len(rows) - len(beside)
        text = f"{min(beside):.0f}-{max(beside):.0f} mm" if beside else "-"
        return text + (f" ({never} never closed)" if never else "")

    wins = [p for p in probes if p.success]
    losses = [p for p in probes if not p.success]
    return (f"{skill}: {len(wins)}/{len(probes)}; fingers closed {spread(wins)} beside the item's centre in "
            f"successes, {spread(losses)} in failures")
