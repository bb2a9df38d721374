"""A policy rollout in Rerun, next to a demonstration of the same skill in the same scene.

At each inference the policy's predicted action chunk is logged: its joint targets (points, over the
frames they are meant for, against the targets actually executed) and the future end-effector path
(forward kinematics of the predicted joint targets, a 3D line). Also the active skill adapter and the
skill's success-check progress (e.g. butter coverage) at every step. The demonstration is the
scripted expert (or any controller) run from the same seed through the same `rollout()`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch
from tqdm.auto import tqdm

from pipeline.evaluate import EVAL_SEED, PolicyController, rollout
from pipeline.skill_library import SHIPPED_LIBRARY
from sim.env import KitchenEnv
from sim.kitchen import Kitchen
from sim.skills import get_skill
from viz import rerun_compat as rc
from viz.episode import (ACTION_COLOR, ARM_JOINTS, PREDICTED_COLOR, STATE_COLOR, LogOptions, Series, log_image,
                         log_series, metadata_markdown)
from viz.scene3d import SceneLogger



class ExpertController:
    """The kitchen's scripted expert behind the controller interface `rollout()` drives."""

    def __init__(self, env: KitchenEnv, seed: int = 0):
        self.env, self.seed, self.skill = env, seed, None
        self._expert = None

    def reset(self, skill: str | None = None) -> None:
        from sim.experts import make_expert

        self.skill = skill or self.skill
        self._expert = make_expert(self.skill, self.env.kitchen, seed=self.seed)

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return self._expert.act()


class ChunkTap:
    """Records every action chunk a LeRobot policy predicts (unnormalised by the controller's
    postprocessor) while a rollout runs. Wraps `policy.predict_action_chunk` on the instance only,
    and puts it back on exit (PolicyController does not expose the chunks itself)."""

    def __init__(self, controller: PolicyController):
        self.controller = controller
        self.chunks: list[np.ndarray] = []

    def __enter__(self) -> ChunkTap:
        policy = self.controller.policy
        inner = policy.predict_action_chunk

        def tapped(batch):
            chunk = inner(batch)
            with torch.no_grad():
                self.chunks.append(self.controller.post(chunk[0].clone()).cpu().numpy().astype(np.float64))
            return chunk

        policy.predict_action_chunk = tapped
        return self

    def __exit__(self, *exc) -> None:
        del self.controller.policy.predict_action_chunk  # back to the class's method


@dataclass
class SimRun:
    """What one logged sim episode did."""

    root: str
    success: bool
    steps: int
    inferences: int = 0
    chunk_lengths: list[int] = field(default_factory=list)


def log_sim_run(rec: rr.RecordingStream, root: str, controller, skill: str, seed: int, *,
                max_steps: int | None = None, image_size: int = 96, title: str = "",
                options: LogOptions = LogOptions(), extra_metadata: dict[str, Any] | None = None) -> SimRun:
    """Run `controller` on `skill` from `seed` through pipeline.evaluate.rollout and log it under `root`."""
    spec = get_skill(skill)
    env = KitchenEnv(skill, image_size=image_size, max_episode_steps=max_steps or spec.max_steps)
    kitchen = env.kitchen
    if isinstance(controller, ExpertController):
        controller.env = env
    scene = SceneLogger(kitchen.model)
    scene.log_static(rec, f"{root}/scene")
    obs, info = env.reset(seed=seed)  # keeps max_steps; rollout(reset=False) carries on from here
    fps = kitchen.fps
    states, actions, progress, success, poses = [obs["agent_pos"]], [], [info["progress"]], [0.0], [scene.poses(kitchen.data)]
    tcp = [kitchen.ee_pose()[0]]

    def log_frame(frame: int, o: dict) -> None:
        rc.set_frame(rec, frame, fps)
        for cam, img in o["pixels"].items():
            log_image(rec, f"{root}/cameras/{cam}", img, options.jpeg_quality)
        scene.log_dynamic(rec, f"{root}/scene", data=kitchen.data)  # butter, cut, pepper as the sim has them

    log_frame(0, obs)
    bar = tqdm(total=env._max_episode_steps, desc=f"{root} {skill}", unit="step", leave=False)
    tap = ChunkTap(controller) if isinstance(controller, PolicyController) else None
    chunk_frames: list[int] = []

    def on_step(o: dict, action: np.ndarray, inf: dict) -> None:
        frame = len(actions)  # the action was chosen at this frame; its result is frame + 1
        if tap is not None and len(tap.chunks) > len(chunk_frames):
            chunk_frames.append(frame)
            _log_chunk(rec, root, scene, kitchen, tap.chunks[-1], frame, fps)
        actions.append(np.asarray(action, np.float64))
        states.append(o["agent_pos"])
        progress.append(inf["progress"])
        success.append(float(inf["is_success"]))
        poses.append(scene.poses(kitchen.data))
        tcp.append(kitchen.ee_pose()[0])
        log_frame(frame + 1, o)
        bar.update()

    if tap is not None:
        rc.set_frame(rec, 0, fps)
        rec.log(f"{root}/adapter", rr.TextLog(f"adapter: {skill}", level="INFO"))
        with tap:
            ok, _ = rollout(env, controller, skill, seed, on_step=on_step, reset=False)
    else:
        ok, _ = rollout(env, controller, skill, seed, on_step=on_step, reset=False)
    steps = len(actions)
    bar.close()
    env.close()
    frames = np.arange(len(states))
    names = list(Kitchen.joint_names)
    log_series(rec, f"{root}/joints/state", Series(frames, np.asarray(states, np.float64), names), fps, STATE_COLOR)
    log_series(rec, f"{root}/joints/action", Series(frames[:-1], np.asarray(actions), names), fps, ACTION_COLOR)
    log_series(rec, f"{root}/progress", Series(frames, np.stack([progress, success], 1),
                                               ["progress", "success"]), fps, None)
    if tap is not None and tap.chunks:
        pf = np.concatenate([f + np.arange(len(c)) for f, c in zip(chunk_frames, tap.chunks)])
        order = np.argsort(pf, kind="stable")
        pv = np.concatenate(tap.chunks)[order]
        log_series(rec, f"{root}/joints/predicted", Series(pf[order], pv, names), fps, PREDICTED_COLOR, points=True)
    trans, quats = zip(*poses)
    scene.send_poses(rec, f"{root}/scene", rc.frame_indexes(frames, fps), np.stack(trans), np.stack(quats))
    rec.log(f"{root}/scene/tcp_path", rr.LineStrips3D([np.asarray(tcp)], colors=[STATE_COLOR], radii=0.002), static=True)
    meta = {"skill": skill, "seed": seed, "controller": type(controller).__name__, "success": ok, "steps": steps,
            "fps": fps, **(extra_metadata or {})}
    if tap is not None:
        meta |= {"adapter": skill, "inferences": len(tap.chunks),
                 "chunk_length": len(tap.chunks[0]) if tap.chunks else 0}
    rec.log(f"{root}/metadata", rr.TextDocument(metadata_markdown(title or f"{root}: {skill}", meta),
                                                media_type="text/markdown"), static=True)
    return SimRun(root, ok, steps, len(tap.chunks) if tap else 0, [len(c) for c in tap.chunks] if tap else [])


def _log_chunk(rec: rr.RecordingStream, root: str, scene: SceneLogger, kitchen: Kitchen, chunk: np.ndarray,
               frame: int, fps: float) -> None:
    """The future TCP path of one predicted chunk, shown from the frame it was predicted at."""
    scene.data.qpos[:] = kitchen.data.qpos
    path = scene.tcp_path(chunk[:, : len(ARM_JOINTS)], ARM_JOINTS)
    rc.set_frame(rec, frame, fps)
    rec.log(f"{root}/scene/predicted_ee_path", rr.LineStrips3D([path], colors=[PREDICTED_COLOR], radii=0.003))
    rec.log(f"{root}/scene/predicted_ee_path/points", rr.Points3D(path, colors=[PREDICTED_COLOR], radii=0.004))


def rollout_blueprint(roots: list[str]) -> rrb.Blueprint:
    """Demonstration and rollout side by side (columns in `roots` order)."""
    from viz.episode import episode_column

    cams = list(Kitchen.camera_names)
    cols = [episode_column(r, cams, extra=[rrb.TextLogView(origin=f"{r}/adapter", name="adapter")]
                           if r == "rollout" else ()) for r in roots]
    return rc.blueprint(rrb.Horizontal(*cols))


@dataclass
class RolloutViewConfig:
    """`colada viz rollout`: a learned skill's rollout beside the scripted demonstration."""

    skill: str
    library: str | Path = SHIPPED_LIBRARY
    """Skill library holding the base and the skill's adapter (default: the one shipped with the project)."""
    seed: int = EVAL_SEED
    """Scene seed (both runs use it)."""
    max_steps: int | None = None
    """Stop the rollout after this many steps (default: the skill's limit)."""
    demo: bool = True
    """Also run the scripted expert from the same seed, side by side."""
    image_size: int = 96
    device: str = "cpu"


def log_rollout_view(rec: rr.RecordingStream, cfg: RolloutViewConfig,
                     controller: PolicyController | None = None) -> list[SimRun]:
    """Log the demonstration (scripted expert) and the policy rollout; returns both runs."""
    from pipeline.skill_library import SkillLibrary

    get_skill(cfg.skill)
    if controller is None:
        policy, pre, post = SkillLibrary(cfg.library).load_policy([cfg.skill], device=cfg.device)
        controller = PolicyController(policy, pre, post, cfg.skill)
    runs = []
    if cfg.demo:
        runs.append(log_sim_run(rec, "demo", ExpertController(None, cfg.seed), cfg.skill, cfg.seed,
                                image_size=cfg.image_size, title=f"demonstration: {cfg.skill} (scripted expert)"))
    runs.append(log_sim_run(rec, "rollout", controller, cfg.skill, cfg.seed, max_steps=cfg.max_steps,
                            image_size=cfg.image_size, title=f"rollout: {cfg.skill} ({type(controller.policy).__name__})",
                            extra_metadata={"library": str(cfg.library)}))
    for r in runs:
        print(f"viz rollout: {r.root} {cfg.skill} {'success' if r.success else 'no success'} in {r.steps} steps"
              + (f", {r.inferences} chunk predictions" if r.inferences else ""))
    return runs
