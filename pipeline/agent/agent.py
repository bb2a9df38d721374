"""The dialogue state machine (the paper's Algorithm 1) and its two baselines.

COLADA: agree on the ordered skills with the user; for each, look it up in the skill library;
a match above the threshold is proposed and run on agreement; otherwise the agent explains what
is missing, asks for demonstrations, has the robot learn the skill and registers it.
Inverse semantics: the same lookup, but every unknown skill is handed to the human, every time.
Inarticulate: runs the closest known skill whatever its similarity, and never asks.
All three remember recipes agreed in dialogue; only COLADA learns skills and phrasings.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TypeVar

from pipeline.agent.configuration_agent import AgentConfig
from pipeline.agent.llm import Intent, Interpreter
from pipeline.agent.memory import AgentMemory
from pipeline.agent.robot import DemoResult, ExecResult, Robot, TrainResult
from pipeline.agent.session_log import SessionLog
from pipeline.agent.skill_lookup import LibrarySkill, SkillMatcher, words
from pipeline.agent.users import User

EXPECT = {"request": "request", "steps": "steps"}  # every other kind is a yes/no question
R = TypeVar("R")


class SessionOver(Exception):
    """The user left (end of input or script) or asked to stop."""


class DialogueAgent:
    def __init__(self, cfg: AgentConfig, robot: Robot, user: User, matcher: SkillMatcher,
                 interpreter: Interpreter, memory: AgentMemory, log: SessionLog) -> None:
        self.cfg, self.robot, self.user = cfg, robot, user
        self.matcher, self.interpreter, self.memory, self.log = matcher, interpreter, memory, log
        self.kind = cfg.agent
        self.executing = False  # questions asked from now on count as interruptions

    # --- talking ---------------------------------------------------------------------------------
    def say(self, text: str) -> None:
        self.log.write("say", text=text, ask=False, interrupt=False)
        self.user.tell(text)

    def _ask(self, prompt: str, kind: str) -> Intent:
        self.log.write("say", text=prompt, ask=True, kind=kind, interrupt=self.executing)
        reply = self.user.ask(prompt, kind)
        if reply is None:
            raise SessionOver("the user left")
        self.log.write("utterance", text=reply.text, seconds=reply.seconds, kind=kind)
        intent = self.interpreter.interpret(reply.text, EXPECT.get(kind, "yes_no"), prompt)
        self.log.write("intent", tool=intent.tool, args=intent.args.model_dump(), attempts=intent.attempts,
                       note=intent.note, backend=self.interpreter.backend.name)
        if intent.note:
            self.user.tell(f"(Note: {intent.note}.)")
        if intent.tool == "end_session":
            raise SessionOver("the user ended the session")
        return intent

    def _confirm(self, prompt: str, kind: str, tries: int = 3) -> bool:
        """A yes/no question; anything but a clear yes within `tries` answers counts as no."""
        for _ in range(tries):
            intent = self._ask(prompt, kind)
            if intent.tool == "affirm":
                return True
            if intent.tool == "deny":
                return False
            prompt = intent.args.question if intent.tool == "clarify" else f"Please answer yes or no: {prompt}"
        return False

    def _stage(self, stage: str, fn: Callable[[], R], on_error: Callable[[str], R], **info) -> R:
        """Run a robot call as a logged stage; an exception becomes a failed result, not a crash."""
        self.log.write("stage_start", stage=stage, **info)
        try:
            res = fn()
        except Exception as e:  # the robot side is someone else's code: report and carry on
            res = on_error(f"{type(e).__name__}: {e}")
        ok = getattr(res, "ok", getattr(res, "success", None))
        if isinstance(res, DemoResult):
            ok = res.n_ok > 0
        extra = {"losses": [round(x, 5) for x in res.losses]} if getattr(res, "losses", None) else {}
        if getattr(res, "recording", None):
            extra["recording"] = str(res.recording)
        self.log.write("stage_end", stage=stage, ok=ok, seconds=getattr(res, "seconds", 0.0),
                       error=getattr(res, "error", ""), **extra, **info)
        return res

    # --- session ---------------------------------------------------------------------------------
    def run(self) -> None:
        self.log.write("session_start", agent=self.kind, encoder=self.matcher.encoder.name,
                       rule=vars(self.matcher.rule), llm=self.interpreter.backend.name,
                       skills={n: s.texts() for n, s in self.matcher.skills.items()})
        task = None
        try:
            task, steps = self.agree_plan()
            if steps:
                self.execute_plan(task, steps)
        except SessionOver as e:
            self.log.write("session_over", reason=str(e), during="execution" if self.executing else "dialogue")
            if self.executing:
                self.log.write("task_result", task=task, success=False, judged_by="session ended")

    def agree_plan(self) -> tuple[str | None, list[str] | None]:
        """GetOrderedListOfSkillsRequestedToBeExecuted: talk until the user confirms the steps."""
        task, steps, source = None, None, None
        prompt, kind = "Hello! What would you like me to make?", "request"
        for _ in range(self.cfg.max_turns):
            intent = self._ask(prompt, kind)
            a = intent.args
            if intent.tool == "request_task":
                task = a.task
                if a.steps:
                    steps, source = list(a.steps), "user"
                elif recipe := self.memory.recipe(task):
                    steps, source = recipe, "memory"
                    self.say(f"I remember how to make a {task}.")
                    if self.kind == "colada" and all(self.matcher.lookup(s).match for s in steps):
                        # Known recipe, every step a known skill: nothing to ask the user.
                        self.say(self._plan_text(task, steps) + " I know every step, so I will start.")
                        self._plan_agreed(task, steps, source)
                        return task, steps
                else:
                    steps = None
                    prompt, kind = f"I don't know how to make a {task} yet. What are the steps?", "steps"
                    continue
            elif intent.tool == "give_steps":
                steps, source = list(a.steps), "user"
            elif intent.tool == "affirm" and kind == "confirm_plan":
                self._plan_agreed(task, steps, source)
                return task, steps
            elif intent.tool == "deny" and kind == "confirm_plan":
                steps = None
                prompt, kind = "Okay. What are the steps, in order?", "steps"
                continue
            elif intent.tool == "deny" and kind == "steps":
                task, steps = None, None
                prompt, kind = "Without the steps I cannot make it. What would you like me to make?", "request"
                continue
            elif intent.tool == "clarify":
                prompt = intent.args.question
                continue
            else:  # a yes/no where none was asked
                prompt = "What would you like me to make?" if steps is None else prompt
                continue
            prompt, kind = self._plan_text(task, steps) + " Is that right?", "confirm_plan"
        self.say("We could not agree on a plan, so I will stop here.")
        return None, None

    def _plan_text(self, task: str | None, steps: list[str]) -> str:
        lines = []
        for i, step in enumerate(steps, 1):
            r = self.matcher.lookup(step)
            self.log.write("lookup", phase="plan", step=i, **r.to_log())
            if self.kind == "inarticulate":
                lines.append(f"{i}. {step} (my skill '{r.closest}')")
            elif r.match:
                lines.append(f"{i}. {step} (my skill '{r.best}', similarity {r.score:.2f})")
            else:
                lines.append(f"{i}. {step} (I don't know this one yet)")
        return f"To make {'a ' + task if task else 'this'} I will: " + "; ".join(lines) + "."

    def _plan_agreed(self, task: str | None, steps: list[str], source: str | None) -> None:
        self.log.write("plan", task=task, steps=steps, source=source)
        if task and source == "user":
            self.memory.remember_recipe(task, steps)
        if self.kind == "colada" and not self.cfg.propose_each_skill:
            # The plan text proposed a skill for each matched step and the user agreed: ground the
            # user's words to those skills.
            for step in steps:
                r = self.matcher.lookup(step)
                if r.match:
                    self._learn_phrasing(r.best, step)
        self.memory.save()

    def _learn_phrasing(self, skill: str, step: str) -> None:
        self.matcher.add_phrasing(skill, step)
        self.memory.remember_phrasing(skill, step)

    # --- execution -------------------------------------------------------------------------------
    def execute_plan(self, task: str | None, steps: list[str]) -> None:
        self.robot.reset_scene(task or "custom task")
        self.executing = True
        done = [self.do_step(i, s) for i, s in enumerate(steps, 1)]
        judged = self.robot.task_success(task) if task else None
        success = judged if judged is not None else all(done)
        self.log.write("task_result", task=task, success=success, steps_ok=done,
                       judged_by="robot" if judged is not None else "steps")
        what = f"the {task}" if task else "the task"
        self.say(f"Done: {what} is finished." if success else f"I could not finish {what}.")
        self.executing = False

    def do_step(self, i: int, step: str) -> bool:
        r = self.matcher.lookup(step)
        self.log.write("lookup", phase="execute", step=i, **r.to_log())
        if self.kind == "inarticulate":
            if r.closest is None:
                self.log.write("decision", step=i, action="skip", reason=r.reason)
                return False
            self.log.write("decision", step=i, action="execute_closest", skill=r.closest)
            return self._run_skill(i, step, r.closest)
        reason = r.reason
        if r.match:
            if not self.cfg.propose_each_skill or self._confirm(
                    f"Next: '{step}'. I can do this with my skill '{r.best}' (similarity {r.score:.2f}). Shall I?",
                    "propose"):
                self.log.write("decision", step=i, action="execute", skill=r.best)
                if self.kind == "colada" and self.cfg.propose_each_skill:
                    self._learn_phrasing(r.best, step)
                    self.memory.save()
                return self._run_skill(i, step, r.best)
            reason = f"you did not want my skill '{r.best}' for it"
        self.say(f"I don't know how to '{step}' yet: {reason}.")
        if self.kind == "inverse_semantics":
            self.log.write("decision", step=i, action="ask_human", reason=reason)
            return self._assist(i, step)
        self.log.write("decision", step=i, action="teach", reason=reason)
        return self._teach(i, step)

    def _run_skill(self, i: int, step: str, skill: str) -> bool:
        res = self._stage("execute", lambda: self.robot.execute(skill), lambda err: ExecResult(False, 0.0, err),
                          step=i, skill=skill)
        self.log.write("exec", step=i, text=step, skill=skill, executor="robot",
                       origin=self.matcher.skills[skill].origin, success=res.success, seconds=res.seconds)
        if not res.success:
            self.say(f"My skill '{skill}' did not succeed{': ' + res.error if res.error else ''}.")
        return res.success

    def _assist(self, i: int, step: str) -> bool:
        if not self._confirm(f"Could you please '{step}' for me?", "assist_request"):
            self.say(f"Then I have to leave out '{step}'.")
            self.log.write("exec", step=i, text=step, skill=None, executor="nobody", success=False)
            return False
        res = self._stage("assist", lambda: self.robot.human_perform(step), lambda err: ExecResult(False, 0.0, err),
                          step=i)
        self.log.write("exec", step=i, text=step, skill=None, executor="human", success=res.success,
                       seconds=res.seconds)
        self.say("Thank you!" if res.success else f"That step did not work out{': ' + res.error if res.error else ''}.")
        return res.success

    def _teach(self, i: int, step: str) -> bool:
        n = self.cfg.n_demos
        if not self._confirm(f"Could you teach me? Please give me {n} demonstrations of '{step}' "
                             "with the teleoperation device.", "demo_request"):
            self.say("Okay, no demonstrations.")
            return self._assist(i, step)
        name = self._new_skill_name(step)
        paths: list = []
        step_done = False
        for round_ in range(self.cfg.max_demo_rounds + 1):
            want = n - len(paths)
            res = self._stage("demo", lambda: self.robot.record_demos(name, step, want),
                              lambda err: DemoResult(0, want, [], 0.0, err), step=i, skill=name, n=want)
            paths += list(res.paths)[: res.n_ok]
            step_done = step_done or (res.n_ok > 0 if res.step_done is None else res.step_done)
            if len(paths) >= n:
                break
            self.say(f"{res.n_ok} of {res.n_requested} demonstrations passed the success check"
                     f"{' (' + res.error + ')' if res.error else ''}.")
            if round_ == self.cfg.max_demo_rounds or not self._confirm(
                    f"Could you record {n - len(paths)} more?", "more_demos"):
                break
        # Whether a demonstration did the step in the task's scene (Robot.record_demos says so).
        self.log.write("exec", step=i, text=step, skill=None, executor="demonstration", success=step_done)
        if len(paths) < n:
            self.say(f"I have {len(paths)} good demonstrations of '{step}' but need {n}, so I cannot learn it now.")
            return step_done or self._assist(i, step)
        tr = self._stage("train", lambda: self.robot.learn_skill(name, step, paths),
                         lambda err: TrainResult(False, 0.0, err), step=i, skill=name)
        if tr.ok:
            self.matcher.add_skill(LibrarySkill(name, step, origin="learned"))
            self.memory.remember_skill(name, step, [str(p) for p in paths])
            self.memory.save()
            self.say(f"Thank you! I learned a new skill, '{name}'.")
            if not step_done:
                self.say(f"The demonstration here did not pass its check, so I will '{step}' with my new skill.")
                return self._run_skill(i, step, name)
        else:
            self.say(f"Learning '{step}' failed ({tr.error or 'no reason given'}); I will ask again next time.")
        return step_done

    def _new_skill_name(self, step: str) -> str:
        lex = self.matcher.lexicon
        ws = [w for w in words(step) if w not in lex.politeness and w not in lex.non_objects] or words(step) or ["skill"]
        base = re.sub(r"[^a-z0-9_]", "", "_".join(ws[:3])) or "skill"
        name, k = base, 2
        while name in self.matcher.skills:
            name, k = f"{base}_{k}", k + 1
        return name
