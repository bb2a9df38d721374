"""The dialogue agent's robot in the simulated kitchen: skills run by the ACT-LoRA policy with their
adapters, demonstrations recorded to MCAP (the scripted demonstrator stands in for the user's
teleoperation), converted to the skill's LeRobot dataset, learned as a new adapter and registered.

Implements `pipeline.agent.robot.Robot` over the public functions of the other stages only.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np

from pipeline.agent.configuration_agent import EncoderConfig
from pipeline.agent.robot import DemoResult, ExecResult, SkillEntry, TrainResult
from pipeline.agent.session import cached_encoder
from pipeline.convert import ConvertConfig, convert
from pipeline.evaluate import PolicyController
from pipeline.skill_library import SkillLibrary
from pipeline.train import FinetuneConfig, finetune
from recorders.session import RecordingSession
from recorders.sources import ScriptedExpertSource, Source
from sim.env import KitchenEnv
from sim.experts import make_expert
from sim.skills import SKILLS
from sim.tasks import TASKS


@dataclass
class SimRobotConfig:
    """Where the simulated robot keeps its skills and data, and how it learns."""

    library: Path = Path("skills")
    """Skill library: the base and one adapter per skill."""
    pretrained_skills: tuple[str, ...] = ()
    """Skills that came with the base (the rest were learned); default: those pretrained with it."""
    datasets_dir: Path = Path("datasets")
    recordings_dir: Path = Path("recordings")
    seed: int = 0
    """Scene seed of each task; demonstrations use fresh scenes from `demo_seed`."""
    demo_seed: int = 5000
    demo_noise: float = 0.002
    """The stand-in demonstrator's waypoint noise (m): demonstrations are not identical."""
    image_size: int = 96
    finetune_steps: int = FinetuneConfig.steps
    finetune_batch_size: int = 16
    device: str = "cpu"
    execute_timeout_steps: int | None = None
    """Cap on policy steps per skill (None: the skill's own limit)."""
    on_step: object | None = field(default=None, repr=False)
    """Optional callback (skill, obs, action, info) for every executed step (viz, video)."""


class _LiveScene(gym.Wrapper):
    """The task's scene as a recording env: `reset` continues from where the kitchen is."""

    def __init__(self, env: KitchenEnv, skill: str):
        super().__init__(env)
        self._skill = skill

    def reset(self, *, seed=None, options=None):
        return self.env.begin_skill(self._skill)


class _Demonstrator(ScriptedExpertSource):
    """The scripted expert of kitchen skill `kitchen_skill`, recording under the new skill's name."""

    def __init__(self, kitchen_skill: str, noise: float):
        super().__init__(noise=noise)
        self.kitchen_skill = kitchen_skill

    def reset(self, kitchen, skill: str, seed: int) -> None:
        super().reset(kitchen, self.kitchen_skill, seed)


class _PolicySource(Source):
    """The learned policy as the recorder's source: every execution is an MCAP episode too."""

    device = "policy"

    def __init__(self, controller: PolicyController, skill_name: str, on_step=None):
        self.controller, self.skill_name, self.on_step = controller, skill_name, on_step

    def reset(self, kitchen, skill: str, seed: int) -> None:
        self.controller.reset(self.skill_name)

    def act(self, observation: dict) -> np.ndarray:
        action = self.controller.act(observation)
        if self.on_step is not None:
            self.on_step(self.skill_name, observation, action, {})
        return action


class SimRobot:
    """`pipeline.agent.robot.Robot` in the MuJoCo kitchen."""

    def __init__(self, config: SimRobotConfig = SimRobotConfig()):
        self.config = config
        self.library = SkillLibrary(config.library)
        self.env = KitchenEnv("place_bread", image_size=config.image_size)
        self._controller: PolicyController | None = None
        self._demos = 0  # demonstrations recorded so far (each gets a fresh scene seed)
        pretrained = self.library.base_info().get("pretraining", {}).get("skills", [])
        self._pretrained = set(config.pretrained_skills or pretrained)
        self.env.reset(seed=config.seed)

    # ----------------------------------------------------------------------------------- library
    def known_skills(self) -> list[SkillEntry]:
        entries = []
        for name in self.library.list_skills():
            info = self.library.skill_info(name)
            entries.append(SkillEntry(name, info.description, "pretrained" if name in self._pretrained else "learned"))
        return entries

    def _policy(self) -> PolicyController:
        if self._controller is None:
            policy, pre, post = self.library.load_policy(device=self.config.device)
            self._controller = PolicyController(policy, pre, post)
        return self._controller

    # ----------------------------------------------------------------------------------- scene
    def reset_scene(self, task: str) -> None:
        first = TASKS[task][0] if task in TASKS else "place_bread"
        self.env.reset(seed=self.config.seed, options={"skill": first, "preconditions": ()})

    def task_success(self, task: str) -> bool | None:
        if task not in TASKS:
            return None
        return all(SKILLS[s].success(self.env.kitchen) for s in TASKS[task])

    def _kitchen_skill(self, name: str, description: str) -> str:
        """What the user means: the kitchen skill a demonstrator would perform for this request."""
        if name in SKILLS:
            return name
        minilm = EncoderConfig(name="minilm")  # the offline encoder, whichever the agent uses
        encoder = cached_encoder(minilm.name, minilm.clip_model, minilm.device)
        texts = [f"{s.name.replace('_', ' ')}: {s.description}" for s in SKILLS.values()]
        emb = encoder.encode([description, *texts])
        return list(SKILLS)[int(np.argmax(emb[1:] @ emb[0]))]

    # ----------------------------------------------------------------------------------- acting
    def execute(self, skill_name: str) -> ExecResult:
        """Run the skill with its adapter in the task's scene, recorded to
        `recordings_dir/_executions/<skill>/` (the session view shows it)."""
        controller = self._policy()
        kitchen_skill = self._kitchen_skill(skill_name, self.library.skill_info(skill_name).description)
        out = Path(self.config.recordings_dir) / "_executions" / skill_name
        session = RecordingSession(skill_name, out, env=_LiveScene(self.env, kitchen_skill))
        t0 = self.env.kitchen.time
        result = session.record_episode(_PolicySource(controller, skill_name, self.config.on_step),
                                        seed=self.config.seed, max_steps=self.config.execute_timeout_steps,
                                        notes="executed by the policy")
        return ExecResult(bool(result.success), self.env.kitchen.time - t0, recording=result.path)

    def human_perform(self, description: str) -> ExecResult:
        skill = self._kitchen_skill("", description)
        t0 = self.env.kitchen.time
        self.env.begin_skill(skill)
        expert = make_expert(skill, self.env.kitchen, seed=self.config.seed)
        for _ in range(self.env.skill.max_steps):
            *_, terminated, _, _ = self.env.step(expert.act())
            if terminated:
                return ExecResult(True, self.env.kitchen.time - t0)
        return ExecResult(False, self.env.kitchen.time - t0)

    # ----------------------------------------------------------------------------------- learning
    def record_demos(self, skill_name: str, description: str, n: int) -> DemoResult:
        """`n` demonstrations in fresh scenes set up for the skill (the user resets the scene between
        demonstrations), then the step itself in the task's scene, also recorded: it counts as one
        more demonstration when it passes the check, and leaves the step done."""
        kitchen_skill = self._kitchen_skill(skill_name, description)
        out = Path(self.config.recordings_dir) / skill_name
        source = _Demonstrator(kitchen_skill, self.config.demo_noise)
        fresh = KitchenEnv(kitchen_skill, image_size=self.config.image_size)
        runs = [(RecordingSession(skill_name, out, env=fresh), self.config.demo_seed + self._demos + i)
                for i in range(n)]
        runs.append((RecordingSession(skill_name, out, env=_LiveScene(self.env, kitchen_skill)), self.config.seed))
        self._demos += n
        paths, seconds, success = [], 0.0, False
        for session, seed in runs:
            result = session.record_episode(source, seed=seed, notes=f"demonstration of {description!r}")
            print(f"{skill_name}  {result.line()}", flush=True)
            seconds += result.steps / self.env.kitchen.fps
            success = bool(result.success)
            if result.path is not None and success:
                paths.append(result.path)
        fresh.close()
        return DemoResult(len(paths), n, paths, seconds, step_done=success)  # the last run is the task's scene

    def learn_skill(self, skill_name: str, description: str, demos: list[Path]) -> TrainResult:
        t0 = time.perf_counter()
        try:
            convert(skill_name, demos, ConvertConfig(datasets_dir=self.config.datasets_dir, task=description,
                                                     only_success=True))
            trained = finetune(FinetuneConfig(skill=skill_name, datasets_dir=self.config.datasets_dir,
                                              library=self.config.library, steps=self.config.finetune_steps,
                                              batch_size=self.config.finetune_batch_size, device=self.config.device))
            if self._controller is not None:  # hot-add the new adapter to the loaded base
                self.library.attach_skill(self._controller.policy, skill_name)
        except (ValueError, RuntimeError, OSError) as error:
            return TrainResult(False, time.perf_counter() - t0, str(error))
        return TrainResult(True, time.perf_counter() - t0, losses=trained.losses)


def copy_library(source: Path, target: Path) -> Path:
    """A private copy of a skill library (the study's participants each teach their own robot)."""
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(source, target)
    return target


def study_robot_factory(library: Path, out_dir: Path, **config):
    """Robots for `study`: each (agent, trial) teaches its own copy of `library`, with its own data."""

    def factory(agent: str, trial: int) -> SimRobot:
        run = Path(out_dir) / agent / f"trial{trial}"
        return SimRobot(SimRobotConfig(library=copy_library(Path(library), run / "skills"),
                                       datasets_dir=run / "datasets", recordings_dir=run / "recordings",
                                       **config))

    return factory


def make_robot(agent: str = "colada", config: SimRobotConfig | None = None) -> SimRobot:
    """The agent's robot factory (`AgentConfig.robot`)."""
    return SimRobot(config or SimRobotConfig())
