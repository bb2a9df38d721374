"""OpenAI-compatible backend against a local chat-completions server on 127.0.0.1.

There is no language model here: the server below speaks the chat-completions protocol (with
tool calls) and answers from a queue of canned replies, which is the network boundary. The
`openai` client, schema validation, retries, the fallback and the agent around them are real.
"""

from __future__ import annotations

import json
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from test_agent_support import KitchenDouble, agent_config

from pipeline.agent.configuration_agent import LLMConfig
from pipeline.agent.llm import Interpreter, OpenAIBackend, RuleBackend
from pipeline.agent.metrics import log_metrics
from pipeline.agent.session import run_session
from pipeline.agent.session_log import read_log
from pipeline.agent.users import ScriptedUser


def tool_reply(name: str, args: dict | str) -> dict:
    arguments = args if isinstance(args, str) else json.dumps(args)
    return {"role": "assistant", "content": None,
            "tool_calls": [{"id": "call_1", "type": "function", "function": {"name": name, "arguments": arguments}}]}


class ChatServer:
    """Minimal /v1/chat/completions server: pops one canned assistant message per request."""

    def __init__(self) -> None:
        self.replies: list[dict] = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append(body)
                msg = outer.replies.pop(0) if outer.replies else {"role": "assistant", "content": "nothing queued"}
                data = json.dumps({"id": "x", "object": "chat.completion", "created": 0, "model": body["model"],
                                   "choices": [{"index": 0, "message": msg, "finish_reason": "tool_calls"}]}).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *a):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = ChatServer()
    yield s
    s.close()


def interpreter(url: str, retries: int = 2, fallback=None) -> Interpreter:
    return Interpreter(OpenAIBackend(LLMConfig(backend="openai", base_url=url, model="local", timeout_s=5)),
                       retries, fallback)


def test_valid_tool_call_and_request_shape(server):
    server.replies = [tool_reply("request_task", {"task": "veggie sandwich", "steps": ["add lettuce", "add pepper"]})]
    intent = interpreter(server.url).interpret("a veggie sandwich is lettuce and pepper", "request", "What?")
    assert intent.tool == "request_task" and intent.args.steps == ["add lettuce", "add pepper"] and intent.attempts == 1
    req = server.requests[0]
    assert {t["function"]["name"] for t in req["tools"]} == {"request_task", "give_steps", "affirm", "deny", "clarify", "end_session"}
    assert req["messages"][0]["role"] == "system" and req["messages"][-1] == {"role": "user", "content": "a veggie sandwich is lettuce and pepper"}


def test_invalid_output_is_retried_then_refused(server):
    server.replies = [tool_reply("give_steps", "{not json"), tool_reply("give_steps", {"steps": []}),
                      tool_reply("give_steps", {"steps": ["add lettuce"]})]
    intent = interpreter(server.url).interpret("add lettuce", "steps", "")
    assert intent.tool == "give_steps" and intent.attempts == 3 and "schema" in intent.note
    assert "invalid" in server.requests[1]["messages"][-1]["content"]
    server.replies = [tool_reply("launch_rocket", {}), tool_reply("affirm", {"extra": 1}), tool_reply("deny", {"reason": 5})]
    intent = interpreter(server.url).interpret("yes", "yes_no", "")
    assert intent.tool == "clarify" and "invalid output" in intent.note  # never an unchecked action


def test_endpoint_down_falls_back_or_asks_again():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once the block ends: nothing listens there
    url = f"http://127.0.0.1:{port}/v1"
    intent = interpreter(url, fallback=RuleBackend()).interpret("yes", "yes_no", "Shall I?")
    assert intent.tool == "affirm" and "unreachable" in intent.note and "built-in parser" in intent.note
    intent = interpreter(url).interpret("yes", "yes_no", "Shall I?")
    assert intent.tool == "clarify" and "unreachable" in intent.note


def test_session_over_openai_backend(server, tmp_path):
    server.replies = [
        {"role": "assistant", "content": "Which sandwich would you like?"},  # plain text: relayed, not acted on
        tool_reply("request_task", {"task": "cheese sandwich", "steps": ["slice the cheese", "put the bread on the plate"]}),
        tool_reply("affirm", {}),
    ]
    cfg = agent_config(tmp_path, llm=LLMConfig(backend="openai", base_url=server.url, model="local", timeout_s=5))
    path = run_session(cfg, KitchenDouble(), ScriptedUser(["hi", "a cheese sandwich: slice the cheese, bread on plate", "yes"]))
    events = read_log(path)
    said = [e["text"] for e in events if e["event"] == "say"]
    assert said[1] == "Which sandwich would you like?"
    assert all(e["backend"] == "openai" for e in events if e["event"] == "intent")
    assert log_metrics(path)["task_success"] is True
