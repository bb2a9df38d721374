"""Dialogue agent: COLADA's dialogue state machine, its two baselines, skill lookup and the study.

Public entry points: `chat` (one session, interactive or scripted) and `study` (the paper's
two-phase comparison); the robot side is `pipeline.agent.robot.Robot`.
"""

from pipeline.agent.configuration_agent import AgentConfig, EncoderConfig, LLMConfig, LookupConfig
from pipeline.agent.robot import DemoResult, ExecResult, Robot, SkillEntry, TrainResult
from pipeline.agent.session import chat, run_session
from pipeline.agent.study import study

__all__ = ["AgentConfig", "EncoderConfig", "LLMConfig", "LookupConfig", "DemoResult", "ExecResult", "Robot",
           "SkillEntry", "TrainResult", "chat", "run_session", "study"]
