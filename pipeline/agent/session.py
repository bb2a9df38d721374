"""Assemble and run one agent session: robot + user + lookup + language model + memory + log."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import yaml

from pipeline.agent.agent import DialogueAgent
from pipeline.agent.configuration_agent import AgentConfig, EncoderConfig
from pipeline.agent.encoders import TextEncoder, make_encoder
from pipeline.agent.llm import Interpreter, make_backend
from pipeline.agent.memory import AgentMemory
from pipeline.agent.metrics import format_metrics, log_metrics
from pipeline.agent.robot import Robot
from pipeline.agent.session_log import SessionLog
from pipeline.agent.skill_lookup import Lexicon, LibrarySkill, SkillMatcher, load_rule, words
from pipeline.agent.users import TerminalUser, User, load_callable, load_script


@functools.lru_cache(maxsize=4)
def cached_encoder(name: str, clip_model: str, device: str) -> TextEncoder:
    """One encoder per process (loading MiniLM takes seconds; sessions reuse it)."""
    return make_encoder(EncoderConfig(name=name, clip_model=clip_model, device=device))


def encoder_for(cfg: AgentConfig) -> TextEncoder:
    e = cfg.encoder
    return cached_encoder(e.name, e.clip_model, e.device)


def build_library(cfg: AgentConfig, robot: Robot, memory: AgentMemory) -> list[LibrarySkill]:
    """The robot's skills, with the shipped aliases and (COLADA only) the phrasings users confirmed.
    Baselines never learn, so they ignore skills learned by COLADA."""
    aliases = {n: d.get("aliases", []) for n, d in (yaml.safe_load(Path(cfg.skills_file).read_text())["skills"]).items()}
    library = []
    for e in robot.known_skills():
        if e.origin == "learned" and cfg.agent != "colada":
            continue
        learned = memory.phrasings.get(e.name, []) if cfg.agent == "colada" else []
        library.append(LibrarySkill(e.name, e.description, e.origin, [*aliases.get(e.name, []), *learned]))
    return library


def make_robot(cfg: AgentConfig) -> Robot:
    try:
        factory = load_callable(cfg.robot)
    except ValueError as e:
        raise ValueError(f"robot backend {e}. Set AgentConfig.robot to a 'module:callable' returning a "
                         "pipeline.agent.robot.Robot") from e
    return factory(cfg.agent)


def run_session(cfg: AgentConfig, robot: Robot, user: User, tag: str | None = None,
                encoder: TextEncoder | None = None) -> Path:
    """One conversation from greeting to task result; returns the JSONL log path (metrics at its end)."""
    memory = AgentMemory.load(cfg.memory_path)
    lexicon = Lexicon(cfg.lookup.lexicon_file)
    lk = cfg.lookup
    rule = load_rule(lk.thresholds_file, cfg.encoder.name, lk.threshold, lk.margin, lk.verb_check, lk.object_check)
    matcher = SkillMatcher(encoder or encoder_for(cfg), rule, lexicon)
    matcher.set_skills(build_library(cfg, robot, memory))
    vocabulary = {w for s in matcher.skills.values() for t in s.texts() for w in words(t)}
    vocabulary |= set(lexicon.verb_to_class) | {w for k, v in memory.recipes.items() for t in [k, *v] for w in words(t)}
    vocabulary |= {"sandwich", "sandwiches", "steps", "step", "recipe", "know", "make"}
    backend, fallback = make_backend(cfg.llm, vocabulary)
    summary = "; ".join(f"{s.name}: {s.description}" for s in matcher.skills.values())
    interpreter = Interpreter(backend, cfg.llm.retries, fallback, summary)
    log = SessionLog(cfg.log_dir, tag or cfg.agent)
    try:
        DialogueAgent(cfg, robot, user, matcher, interpreter, memory, log).run()
        log.write("session_end", metrics=log_metrics(log.path))
    finally:
        log.close()
    return log.path


def chat(script: Path | str | None, cfg: AgentConfig, robot: Robot | None = None,
         echo: Callable[[str], None] = print) -> Path:
    """Talk to the agent: interactively (script None or "interactive") or from a script file.
    Prints the session's objective measures and returns its log path."""
    robot = robot or make_robot(cfg)
    if script is None or str(script) == "interactive":
        listen = load_callable(cfg.speech_in) if cfg.speech_in else None
        speak = load_callable(cfg.speech_out) if cfg.speech_out else None
        user: User = TerminalUser(listen, speak, out=echo)
    else:
        user = load_script(Path(script), cfg.scripted_turn_seconds, echo)
    path = run_session(cfg, robot, user)
    echo(format_metrics(log_metrics(path)))
    echo(f"session log: {path}")
    return path
