"""Language understanding for the dialogue agent: one tool interface, two backends.

Every user turn becomes exactly one tool call (an `Intent`). Backends only propose tool calls;
`Interpreter` validates each against its pydantic schema and retries on invalid output, so an
unchecked model output never reaches the state machine. Backends:

- `RuleBackend` (default, offline): a small grammar over the words of the skill library;
- `OpenAIBackend`: any OpenAI-compatible chat-completions endpoint with tool calling
  (OpenAI, vLLM, Ollama, llama.cpp server).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from typing import Annotated, Literal, Protocol

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pipeline.agent.configuration_agent import LLMConfig

Expect = Literal["request", "steps", "yes_no"]
StepText = Annotated[str, Field(min_length=1, max_length=200)]


class _Args(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RequestTask(_Args):
    """The user asks for a task (e.g. a sandwich), optionally listing its steps."""

    task: str = Field(min_length=1, max_length=100, description="the task's name, e.g. 'veggie sandwich'")
    steps: list[StepText] = Field(default_factory=list, max_length=30,
                             description="the ordered steps if the user gave them, each a short imperative phrase")


class GiveSteps(_Args):
    """The user lists (or corrects) the ordered steps of the current task."""

    steps: list[StepText] = Field(min_length=1, max_length=30, description="ordered steps, each a short imperative phrase")


class Affirm(_Args):
    """The user agrees / says yes to the agent's question."""


class Deny(_Args):
    """The user disagrees / says no / refuses."""

    reason: str = Field(default="", max_length=300)


class Clarify(_Args):
    """The utterance cannot be interpreted: ask the user this question."""

    question: str = Field(min_length=1, max_length=300)


class EndSession(_Args):
    """The user wants to stop."""


TOOLS: dict[str, type[_Args]] = {
    "request_task": RequestTask, "give_steps": GiveSteps, "affirm": Affirm, "deny": Deny,
    "clarify": Clarify, "end_session": EndSession,
}


def tool_specs() -> list[dict]:
    """The tools in the chat-completions `tools` format, schemas generated from the models."""
    return [{"type": "function", "function": {"name": n, "description": m.__doc__.strip(),
                                              "parameters": m.model_json_schema()}}
            for n, m in TOOLS.items()]


@dataclass(frozen=True)
class ToolCall:
    name: str
    arguments: str  # JSON text, as a model emits it


@dataclass(frozen=True)
class Intent:
    tool: str
    args: _Args
    attempts: int = 1
    note: str = ""  # what went wrong on the way (endpoint down, invalid output), for the agent to say


class BackendError(RuntimeError):
    """The backend could not produce an answer (endpoint down, timeout, HTTP error)."""


class Backend(Protocol):
    name: str

    def complete(self, messages: list[dict], tools: list[dict], expect: Expect) -> tuple[list[ToolCall], str]:
        """Tool calls proposed for the last user message, and any plain text the model wrote."""
        ...


SYSTEM_PROMPT = """You are the dialogue module of a kitchen robot that makes sandwiches and learns new skills from its user.
Turn every user message into exactly one tool call; never answer in plain text.
- request_task: the user asks for a task; fill `steps` only if the user listed them.
- give_steps: the user lists the ordered steps. Write each step as a short imperative phrase in the user's words
  ("put the bread on the plate", "sprinkle pepper"); one step per action; keep the user's order.
- affirm / deny: answers to a yes/no question ("sure", "go ahead" = affirm; "no", "I can't" = deny).
- clarify: the message is empty, gibberish, or contradicts itself; ask one short question.
- end_session: the user wants to stop.
The robot's current question expects: {expect}.
The robot's skills: {skills}.
Example: user "a veggie sandwich is bread, lettuce, tomato, pepper, then the top slice" ->
request_task(task="veggie sandwich", steps=["place the bread", "add lettuce", "add tomato", "add pepper", "put the top slice on"]).
Example: robot asked "Shall I start?", user "yes please" -> affirm()."""


class OpenAIBackend:
    """An OpenAI-compatible chat-completions endpoint with tool calling."""

    name = "openai"

    def __init__(self, cfg: LLMConfig) -> None:
        import openai

        self._openai = openai
        self.cfg = cfg
        self.client = openai.OpenAI(base_url=cfg.base_url, api_key=os.environ.get(cfg.api_key_env) or "not-needed",
                                    timeout=cfg.timeout_s, max_retries=0)

    def complete(self, messages: list[dict], tools: list[dict], expect: Expect) -> tuple[list[ToolCall], str]:
        try:
            resp = self.client.chat.completions.create(model=self.cfg.model, messages=messages, tools=tools,
                                                       tool_choice=self.cfg.tool_choice, temperature=0)
        except self._openai.APIError as e:  # connection errors, timeouts and HTTP status errors
            raise BackendError(f"{self.cfg.base_url or 'api.openai.com'}: {type(e).__name__}: {e}") from e
        if not resp.choices:
            return [], ""
        msg = resp.choices[0].message
        calls = [ToolCall(c.function.name, c.function.arguments or "{}") for c in (msg.tool_calls or [])
                 if getattr(c, "function", None) is not None]
        return calls, msg.content or ""


# --- offline rule/grammar backend ------------------------------------------------------------------

YES = {"yes", "yeah", "yep", "yup", "sure", "ok", "okay", "correct", "right", "affirmative", "fine", "alright",
       "definitely", "absolutely", "certainly", "y"}
YES_PHRASES = ("go ahead", "please do", "do it", "sounds good", "of course", "that's right", "that is right",
               "let's go", "i will", "i can")
NO = {"no", "nope", "nah", "not", "don't", "dont", "wrong", "incorrect", "never", "cancel", "refuse", "can't",
      "cannot", "won't", "n"}
QUIT = re.compile(r"^(quit|exit|bye|goodbye|stop the session|that's all|that is all|end session)$")
DEFINE = re.compile(r"^(?:to make |making )?(?:an? |the )?(?P<task>[a-z' -]+?)\s*(?: is| are| means| consists of|:|=)\s+(?P<steps>.+)$")
REQUEST = re.compile(r"\b(?:make|prepare|build|cook|fix|assemble|want|like|need|have|get)\s+(?:me |us )?"
                     r"(?:an? |the |some |another )?(?P<task>[a-z' -]+?)(?:\s+(?:please|again|for me|now))*$")
SPLIT = re.compile(r"\s*(?:,\s*(?:and\s+)?(?:then\s+)?|;\s*|\.\s+|\s+and then\s+|\s+then\s+|\s+after that\s+|\s+followed by\s+)")
LEAD = re.compile(r"^(?:first|then|and|next|finally|lastly|after that|afterwards)\s+")
FUNCTION_WORDS = {"a", "an", "the", "i", "you", "me", "it", "is", "are", "to", "of", "on", "in", "and", "with",
                  "please", "can", "could", "would", "what", "do", "how", "my", "your", "this", "that", "for",
                  "some", "then", "first", "now", "want", "make", "like"}


def split_steps(text: str) -> list[str]:
    parts = [LEAD.sub("", p.strip(" .!")).strip() for p in SPLIT.split(text.strip(" .!"))]
    return [p for p in parts if p]


class RuleBackend:
    """Offline grammar: yes/no words, 'make (me) a X', 'X is A, B, then C', step lists.

    `vocabulary` (words of skill texts, task names) tells words from gibberish.
    """

    name = "rules"

    def __init__(self, vocabulary: set[str] | None = None) -> None:
        self.vocabulary = set(vocabulary or ()) | FUNCTION_WORDS | YES | NO

    def _call(self, name: str, **args) -> tuple[list[ToolCall], str]:
        return [ToolCall(name, json.dumps(args))], ""

    def complete(self, messages: list[dict], tools: list[dict], expect: Expect) -> tuple[list[ToolCall], str]:
        text = " ".join(str(messages[-1].get("content") or "").lower().split()).strip(" .!?")
        ws = re.findall(r"[a-z']+", text)
        if not ws:
            return self._call("clarify", question="I didn't catch anything. Could you say that again?")
        if QUIT.match(text):
            return self._call("end_session")
        if not any(w in self.vocabulary for w in ws):
            return self._call("clarify", question=f"Sorry, I don't understand '{text}'. Could you rephrase?")
        if (m := DEFINE.match(text)) and len(steps := split_steps(m["steps"])) >= 2:
            return self._call("request_task", task=m["task"].strip(), steps=steps)
        has_yes = bool(set(ws) & YES) or any(p in text for p in YES_PHRASES)
        has_no = bool(set(ws) & NO)
        if (m := REQUEST.search(text)) and expect != "steps" and not (has_no and not m.start()):
            return self._call("request_task", task=m["task"].strip())
        if has_yes and has_no:
            return self._call("clarify", question="You said both yes and no. Which one do you mean?")
        if expect == "yes_no" or len(ws) <= 3:
            if has_yes:
                return self._call("affirm")
            if has_no:
                return self._call("deny", reason=text)
        if expect == "yes_no":
            return self._call("clarify", question="Please answer yes or no.")
        if has_no and expect == "steps":
            return self._call("deny", reason=text)
        return self._call("give_steps", steps=split_steps(text))


@dataclass
class Interpreter:
    """Turns a user utterance into a validated Intent, retrying a backend's invalid output."""

    backend: Backend
    retries: int = 2
    fallback: Backend | None = None  # used for the turn when `backend` raises BackendError
    skills_summary: str = ""
    history: list[dict] = field(default_factory=list)

    def interpret(self, utterance: str, expect: Expect, question: str) -> Intent:
        if question:
            self.history.append({"role": "assistant", "content": question})
        self.history.append({"role": "user", "content": utterance})
        system = {"role": "system", "content": SYSTEM_PROMPT.format(expect=expect, skills=self.skills_summary)}
        messages = [system, *self.history[-12:]]
        try:
            return self._validated(self.backend, messages, expect)
        except BackendError as e:
            note = f"my language model is unreachable ({e})"
            if self.fallback is None:
                return Intent("clarify", Clarify(question="Could you say that again in a moment?"), note=note)
            intent = self._validated(self.fallback, messages, expect)
            return Intent(intent.tool, intent.args, intent.attempts, note=note + "; I used my built-in parser")

    def _validated(self, backend: Backend, messages: list[dict], expect: Expect) -> Intent:
        errors: list[str] = []
        for attempt in range(1, self.retries + 2):
            calls, text = backend.complete(messages, tool_specs(), expect)
            if not calls and text.strip():
                # Plain text only: safe to relay as a question, never acted on.
                return Intent("clarify", Clarify(question=text.strip()[:300]), attempt)
            problem = self._problem(calls)
            if problem is None:
                c = calls[0]
                return Intent(c.name, TOOLS[c.name].model_validate_json(c.arguments), attempt,
                              note="; ".join(errors))
            errors.append(problem)
            messages = [*messages, {"role": "system", "content": f"Your previous answer was invalid: {problem}. "
                                    "Answer again with exactly one valid tool call."}]
        return Intent("clarify", Clarify(question="Sorry, I could not make sense of that. Could you rephrase?"),
                      self.retries + 1, note=f"my language model gave invalid output ({errors[-1]})")

    @staticmethod
    def _problem(calls: list[ToolCall]) -> str | None:
        if len(calls) != 1:
            return f"expected exactly one tool call, got {len(calls)}"
        c = calls[0]
        if c.name not in TOOLS:
            return f"unknown tool '{c.name}'"
        try:
            TOOLS[c.name].model_validate_json(c.arguments)
        except ValidationError as e:
            return f"arguments of {c.name} do not match its schema: {e.errors()[0]['msg']} at {e.errors()[0]['loc']}"
        return None


def make_backend(cfg: LLMConfig, vocabulary: set[str]) -> tuple[Backend, Backend | None]:
    """The configured backend and its fallback for an unreachable endpoint."""
    if cfg.backend == "rules":
        return RuleBackend(vocabulary), None
    if cfg.backend == "openai":
        return OpenAIBackend(cfg), RuleBackend(vocabulary) if cfg.fallback_to_rules else None
    raise ValueError(f"llm.backend: unknown backend '{cfg.backend}' (choose rules or openai)")
