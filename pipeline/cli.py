"""`colada`: the command line, a thin layer over the functions the tests and the Makefile call."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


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


def _given(**options) -> dict:
    """The options the user gave (not None): the config's own defaults stay the single source of the rest."""
    return {k: v for k, v in options.items() if v is not None}


def _cmd_demo(args: argparse.Namespace) -> None:
    from pipeline.demo import DemoConfig, run_demo
    from pipeline.skill_library import SHIPPED_LIBRARY

    run_demo(DemoConfig(output=Path(args.output), library=args.library or SHIPPED_LIBRARY, seed=args.seed,
                        demos=args.demos, video=not args.no_video, **_given(finetune_steps=args.finetune_steps)))


def _cmd_record(args: argparse.Namespace) -> None:
    from recorders.session import record

    size = args.image_size
    record(args.skill, args.n, args.device, args.out, seed=args.seed, noise=args.noise,
           pause_probability=args.pause_probability, image_size=(size, size), image_format=args.image_format,
           max_steps=args.max_steps, operator=args.operator, notes=args.notes)


def _cmd_convert(args: argparse.Namespace) -> None:
    from pipeline.convert import ConvertConfig, convert

    report = convert(args.skill, args.recordings or f"recordings/{args.skill}", ConvertConfig(
        datasets_dir=args.datasets_dir, topic_map=args.topic_map, fps=args.fps, max_age_s=args.max_age,
        video=not args.png, only_success=args.only_success, skip_invalid=args.skip_invalid, task=args.task))
    print(report.summary())


def _cmd_recover(args: argparse.Namespace) -> None:
    from pipeline.recover import recover

    print(recover(args.file, args.output))


def _cmd_push(args: argparse.Namespace) -> None:
    from pipeline.hub import push

    print(push(args.skill, args.repo, args.datasets_dir, private=args.private, branch=args.branch))


def _cmd_pull(args: argparse.Namespace) -> None:
    from pipeline.hub import pull

    print(pull(args.repo, args.skill, args.datasets_dir, revision=args.revision, overwrite=args.overwrite))


def _cmd_pretrain(args: argparse.Namespace) -> None:
    from pipeline.pretrain import KitchenPretrainConfig, run_pretrain

    cfg = KitchenPretrainConfig(vision=args.vision, device=args.device, policy_type=args.policy,
                                library=args.library, act_dir=args.act_dir, **_given(steps=args.steps))
    if args.skills:
        cfg.skills = tuple(args.skills.replace(",", " ").split())
    run_pretrain(cfg)


def _cmd_finetune(args: argparse.Namespace) -> None:
    from pipeline.train import FinetuneConfig, finetune

    steps = _given(steps=args.steps)
    if args.policy == "act":
        finetune(FinetuneConfig(skill=args.skill, policy_type="act", base_dir=args.act_dir,
                                output_dir=args.act_dir.parent / f"act_{args.skill}", device=args.device, **steps))
    else:
        finetune(FinetuneConfig(skill=args.skill, library=args.library, device=args.device, **steps))


def _cmd_eval(args: argparse.Namespace) -> None:
    from pipeline.evaluate import evaluate_checkpoint, evaluate_library_skill

    if args.policy == "act":
        evaluate_checkpoint(args.act_dir.parent / f"act_{args.skill}", args.skill, args.n)
    else:
        evaluate_library_skill(args.skill, args.library, args.n)


def _cmd_dagger(args: argparse.Namespace) -> None:
    from pipeline.dagger import DaggerConfig, run_dagger

    run_dagger(DaggerConfig(skill=args.skill, library=args.library, rounds=args.rounds, episodes=args.n,
                            eval_episodes=args.eval, **_given(steps=args.steps)))


def _cmd_probe(args: argparse.Namespace) -> None:
    from rich.console import Console
    from rich.table import Table

    from pipeline.evaluate import library_controller
    from pipeline.probe import probe_grasps, probe_summary
    from pipeline.skill_library import SHIPPED_LIBRARY

    probes = probe_grasps(library_controller(args.library or SHIPPED_LIBRARY, args.skill), args.skill, args.n, args.seed)
    table = Table("seed", "success", "closed at step", "TCP - item x, y, z (mm)", "beside (mm)",
                  "planned from the expert's states, beside (mm)",
                  title=f"{args.skill}: where the fingers closed, and where the policy plans the grasp open loop")
    for p in probes:
        offset = "never closed" if p.offset_mm is None else ", ".join(f"{v:+.1f}" for v in p.offset_mm)
        beside = "" if p.beside_mm is None else f"{p.beside_mm:.1f}"
        planned = "" if p.planned_beside_mm is None else f"{p.planned_beside_mm:.1f}"
        table.add_row(str(p.seed), "yes" if p.success else "no", str(p.step or ""), offset, beside, planned)
    Console().print(table)
    print(probe_summary(args.skill, probes))


def _cmd_push_skill(args: argparse.Namespace) -> None:
    from pipeline.skill_library import SkillLibrary

    print(SkillLibrary(args.library).push_skill(args.skill, args.repo, private=args.private))


def _cmd_pull_skill(args: argparse.Namespace) -> None:
    from pipeline.skill_library import SkillLibrary

    print(SkillLibrary(args.library).pull_skill(args.repo, args.skill))


def _agent_config(args: argparse.Namespace):
    from pipeline.agent import AgentConfig, EncoderConfig, LLMConfig, LookupConfig

    cfg = AgentConfig(agent=args.agent, encoder=EncoderConfig(name=args.encoder, clip_model=args.clip_model),
                      lookup=LookupConfig(threshold=args.threshold),
                      llm=LLMConfig(backend=args.llm, base_url=args.llm_base_url, model=args.llm_model),
                      propose_each_skill=args.propose_each_skill, n_demos=args.demos)
    if args.memory:
        cfg.memory_path = Path(args.memory)
    if args.log_dir:
        cfg.log_dir = Path(args.log_dir)
    if args.robot:
        cfg.robot = args.robot
    return cfg


def _cmd_chat(args: argparse.Namespace) -> None:
    from pipeline.agent import chat

    chat(args.script, _agent_config(args))


def _cmd_study(args: argparse.Namespace) -> None:
    from dataclasses import replace

    from pipeline.agent import study

    from pipeline.agent_robot import study_robot_factory

    cfg = replace(_agent_config(args), study_trials=args.trials)
    out = Path(args.out) if args.out else cfg.log_dir.parent / "study"
    from pipeline.skill_library import SHIPPED_LIBRARY

    library = args.library or SHIPPED_LIBRARY
    study(cfg, robot_factory=study_robot_factory(library, out), out_dir=out)


def _cmd_agent_calibrate(args: argparse.Namespace) -> None:
    from pipeline.agent.calibration import main as calibrate

    calibrate(args.rest)


def _viewer(args: argparse.Namespace):
    from viz.output import ViewerConfig

    return ViewerConfig(save=args.save, spawn=args.spawn, serve=args.serve, web_port=args.web_port,
                        grpc_port=args.grpc_port)


def _cmd_viz(args: argparse.Namespace) -> None:
    from viz import views

    if args.view == "dataset":
        views.view_dataset(args.target, args.episode, args.datasets_dir, _viewer(args))
    elif args.view == "mcap":
        views.view_mcap(args.target, _viewer(args))
    elif args.view == "rollout":
        from viz.rollout import RolloutViewConfig

        library = {"library": str(args.library)} if args.library else {}  # default: the shipped library
        views.view_rollout(RolloutViewConfig(args.target, seed=args.seed, max_steps=args.max_steps,
                                             demo=not args.no_demo, **library), _viewer(args))
    else:
        views.view_session(args.target, None, _viewer(args))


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
    p = add("record", _cmd_record, "record demonstrations of a skill, one MCAP file per episode")
    p.add_argument("skill")
    p.add_argument("-n", type=int, default=5, help="episodes to keep")
    p.add_argument("--device", default="scripted", help="scripted, keyboard, spacemouse or gamepad")
    p.add_argument("--out", default=None, help="folder [recordings/<skill>]")
    p.add_argument("--seed", type=int, default=None, help="first scene seed [the episode index]")
    p.add_argument("--noise", type=float, default=0.0, help="scripted demonstrator's waypoint noise (m)")
    p.add_argument("--pause-probability", type=float, default=0.0)
    p.add_argument("--image-size", type=int, default=96)
    p.add_argument("--image-format", default="raw", choices=["raw", "png", "jpeg"])
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--operator", default="")
    p.add_argument("--notes", default="")
    p = add("convert", _cmd_convert, "MCAP episodes -> the skill's LeRobot dataset in datasets/<skill>")
    p.add_argument("skill")
    p.add_argument("recordings", nargs="*", help="MCAP files or folders [recordings/<skill>]")
    p.add_argument("--datasets-dir", default="datasets")
    p.add_argument("--topic-map", default="colada", help="colada, ros2_arm or a YAML file")
    p.add_argument("--fps", type=int, default=None)
    p.add_argument("--max-age", type=float, default=None, help="oldest message a frame may take (s)")
    p.add_argument("--png", action="store_true", help="PNG images instead of video")
    p.add_argument("--only-success", action="store_true")
    p.add_argument("--skip-invalid", action="store_true")
    p.add_argument("--task", default=None)
    p = add("recover", _cmd_recover, "rewrite a truncated MCAP recording into a valid, indexed one")
    p.add_argument("file")
    p.add_argument("-o", "--output", default=None)
    p = add("push", _cmd_push, "push datasets/<skill> to the Hugging Face Hub")
    p.add_argument("skill")
    p.add_argument("repo")
    p.add_argument("--private", action="store_true", default=None)
    p.add_argument("--branch", default=None)
    p.add_argument("--datasets-dir", default="datasets")
    p = add("pull", _cmd_pull, "fetch a dataset from the Hugging Face Hub into datasets/")
    p.add_argument("repo")
    p.add_argument("skill", nargs="?")
    p.add_argument("--revision", default=None)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--datasets-dir", default="datasets")
    def policy_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--policy", default="act_lora", choices=["act_lora", "act"],
                       help="act_lora (ours) or act (stock ACT, full fine-tuning baseline)")
        p.add_argument("--library", type=Path, default=Path("skills"))
        p.add_argument("--act-dir", type=Path, default=Path("outputs/act/base"),
                       help="stock ACT baseline checkpoint (POLICY=act)")
        p.add_argument("--device", default="cpu")

    p = add("pretrain", _cmd_pretrain, "record, convert and pretrain the shared base on the pretraining skills")
    p.add_argument("--skills", default="", help="comma or space separated [the 8 pretraining skills]")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps [KitchenPretrainConfig.steps]")
    p.add_argument("--vision", action="store_true", help="the GPU configuration: three cameras")
    policy_args(p)
    p = add("finetune", _cmd_finetune, "learn a new skill's adapter from datasets/<skill> and register it")
    p.add_argument("skill")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps [FinetuneConfig.steps, 4000]")
    policy_args(p)
    p = add("eval", _cmd_eval, "rollouts of a skill with its adapter; success rate with a Wilson 95%% interval")
    p.add_argument("skill")
    p.add_argument("-n", type=int, default=20)
    policy_args(p)
    p = add("dagger", _cmd_dagger, "retrain a kitchen skill's adapter on its own rollouts, labelled by the scripted expert")
    p.add_argument("skill")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("-n", type=int, default=100, help="rollouts recorded per round")
    p.add_argument("--steps", type=int, default=None, help="training steps per round [FinetuneConfig.steps, 4000]")
    p.add_argument("--eval", type=int, default=20, help="evaluation rollouts after each round (0: none)")
    p.add_argument("--library", type=Path, default=Path("skills"))
    p = add("probe", _cmd_probe, "where a pick-and-place skill's fingers close relative to the item, per rollout")
    p.add_argument("skill")
    p.add_argument("-n", type=int, default=20)
    p.add_argument("--seed", type=int, default=100_000, help="first scene seed [the evaluation seeds]")
    p.add_argument("--library", type=Path, default=None, help="skill library [policies/pretrained/kitchen, the shipped one]")
    p = add("push-skill", _cmd_push_skill, "push a skill's adapter (with a card naming its base) to the Hub")
    p.add_argument("skill")
    p.add_argument("repo")
    p.add_argument("--private", action="store_true", default=None)
    p.add_argument("--library", type=Path, default=Path("skills"))
    p = add("pull-skill", _cmd_pull_skill, "fetch a skill's adapter from the Hub (its base must be loaded)")
    p.add_argument("repo")
    p.add_argument("skill", nargs="?")
    p.add_argument("--library", type=Path, default=Path("skills"))
    def agent_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--agent", default="colada", choices=["colada", "inverse_semantics", "inarticulate"])
        p.add_argument("--encoder", default="minilm", choices=["minilm", "clip"])
        p.add_argument("--clip-model", default="openai/clip-vit-base-patch32", help="CLIP name or local folder")
        p.add_argument("--llm", default="rules", choices=["rules", "openai"],
                       help="rules (offline) or any OpenAI-compatible chat endpoint with tool calling")
        p.add_argument("--llm-base-url", default=None, help="e.g. http://127.0.0.1:11434/v1 (Ollama)")
        p.add_argument("--llm-model", default="gpt-4o-mini")
        p.add_argument("--threshold", type=float, default=None, help="lookup threshold [calibrated per encoder]")
        p.add_argument("--propose-each-skill", action="store_true", help="Algorithm 1's per-skill proposals")
        p.add_argument("--demos", type=int, default=5, help="demonstrations asked per new skill")
        p.add_argument("--memory", default=None, help="task memory file [outputs/agent/memory.json]")
        p.add_argument("--log-dir", default=None, help="session logs [outputs/agent/sessions]")
        p.add_argument("--robot", default=None, help="robot backend module:callable [the sim kitchen]")

    p = add("chat", _cmd_chat, "talk with the robot in the simulated kitchen")
    p.add_argument("--script", default=None, help="a scripted user (YAML/JSON) instead of the terminal")
    agent_args(p)
    p = add("study", _cmd_study, "the paper's two-phase study: COLADA vs the two baseline agents")
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--library", type=Path, default=None,
                   help="pretrained skill library each participant's robot starts from (copied) [the shipped one]")
    p.add_argument("--out", default=None)
    agent_args(p)
    p = add("agent-calibrate", _cmd_agent_calibrate, "fit the skill-lookup threshold on the paraphrase set")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="--encoder minilm|clip --wrong-cost 5 --write")
    p = add("viz", _cmd_viz, "Rerun views: a dataset episode, an MCAP recording, a rollout, a dialogue session")
    p.add_argument("view", choices=["dataset", "mcap", "rollout", "session"])
    p.add_argument("target", help="skill (dataset, rollout), MCAP file (mcap) or session log (session)")
    p.add_argument("--episode", type=int, default=0)
    p.add_argument("--datasets-dir", default="datasets")
    p.add_argument("--library", type=Path, default=None,
                   help="skill library of the rollout [policies/pretrained/kitchen, the shipped one]")
    p.add_argument("--seed", type=int, default=100_000)
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--no-demo", action="store_true", help="rollout only, without the scripted demonstration")
    p.add_argument("--save", default=None, help="the .rrd to write [outputs/viz/<name>.rrd]")
    p.add_argument("--spawn", action="store_true", help="open the native viewer (needs a display)")
    p.add_argument("--serve", action="store_true", help="serve the web viewer on 127.0.0.1")
    p.add_argument("--web-port", type=int, default=9090)
    p.add_argument("--grpc-port", type=int, default=9876, help="the web viewer's data server port (--serve)")
    p = add("demo", _cmd_demo, "the main job: see README")
    p.add_argument("--output", default="outputs/demo")
    p.add_argument("--library", type=Path, default=None,
                   help="the pretrained skill library it starts from (copied, never modified) [the shipped base]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demos", type=int, default=5)
    p.add_argument("--finetune-steps", type=int, default=None, help="[FinetuneConfig.steps, 4000]")
    p.add_argument("--no-video", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (KeyError, ValueError, FileNotFoundError, FileExistsError, RuntimeError, ImportError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"colada {args.command}: error: {message}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
