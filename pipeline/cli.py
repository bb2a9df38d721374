"""`colada`: the command line, a thin layer over the functions the tests and the Makefile call."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable


def _cmd_skills(args: argparse.Namespace) -> None:
    from sim.skills import SKILLS
    from sim.tasks import TASKS

    for name, skill in SKILLS.items():
        print(f"{name:16s} {skill.description}" + (f"  [tool: {skill.tool}]" if skill.tool else ""))
    print()
    for task, skills in TASKS.items():
        print(f"{task}: {' -> '.join(skills)}")


def _cmd_bench_sim(args: argparse.Namespace) -> None:
    from sim.bench import BenchSimConfig, bench_sim

    bench_sim(BenchSimConfig(episodes=args.episodes, workers=args.workers))


def _cmd_demo(args: argparse.Namespace) -> None:
    from pipeline.demo import DemoConfig, run_demo

    run_demo(DemoConfig(output=args.output, task=args.task, seed=args.seed))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="colada", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    def add(name: str, func: Callable[[argparse.Namespace], None], help: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(func=func)
        return p

    add("skills", _cmd_skills, "list the kitchen's skills and recipes")
    p = add("bench-sim", _cmd_bench_sim, "scripted-expert success per skill and sim speed")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--workers", type=int, default=2)
    p = add("demo", _cmd_demo, "the main job: see README")
    p.add_argument("--output", default="outputs/demo")
    p.add_argument("--task", default="lettuce_sandwich_with_butter")
    p.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (KeyError, ValueError, FileNotFoundError, FileExistsError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"colada {args.command}: error: {message}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
