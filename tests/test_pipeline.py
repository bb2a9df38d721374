"""The stages end to end on tiny configs: scripted demonstrations -> MCAP -> dataset -> pretrain ->
fine-tune -> rollouts, and the dialogue agent's robot over them. Real sim, real files, real training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.agent.robot import Robot
from pipeline.agent_robot import SimRobot, SimRobotConfig
from pipeline.evaluate import PolicyController, evaluate, wilson_interval
from pipeline.pretrain import (KitchenPretrainConfig, ManifestDifferences, manifest_differences, manifest_path,
                               run_pretrain)
from pipeline.skill_library import SkillLibrary

TINY = {"dim_model": 32, "dim_feedforward": 64, "n_heads": 2, "n_encoder_layers": 1, "n_decoder_layers": 1,
        "n_vae_encoder_layers": 1, "chunk_size": 10, "n_action_steps": 10}


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and abs(hi - 0.161) < 1e-3
    lo, hi = wilson_interval(10, 20)
    assert abs(lo - 0.299) < 1e-3 and abs(hi - 0.701) < 1e-3


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> KitchenPretrainConfig:
    root = tmp_path_factory.mktemp("pipeline")
    cfg = KitchenPretrainConfig(skills=("place_bread", "place_cheese"), episodes=2,
                                episode_multiplier={"place_cheese": 2}, steps=4, refine_steps=3, batch_size=4,
                                recordings_dir=root / "recordings", datasets_dir=root / "datasets",
                                library=root / "skills", policy=TINY)
    run_pretrain(cfg)
    return cfg


def test_make_pretrain_pipeline(workspace: KitchenPretrainConfig) -> None:
    lib = SkillLibrary(workspace.library)
    assert lib.list_skills() == ["place_bread", "place_cheese"]
    for skill, episodes in {"place_bread": 2, "place_cheese": 4}.items():  # cheese: twice `episodes`
        assert len(list((workspace.recordings_dir / skill).glob("episode_*.mcap"))) == episodes
        info = json.loads((workspace.datasets_dir / skill / "meta" / "info.json").read_text())
        assert info["total_episodes"] == episodes, skill
    manifest = (lib.base_dir / "pretrain.json").read_text()
    assert lib.base_hash() in manifest and '"command": "make pretrain"' in manifest
    assert manifest_differences(manifest_path(workspace), workspace) == ManifestDifferences()
    # After the joint training each adapter was learned again alone on the frozen base, on its dataset.
    for skill in workspace.skills:
        training = lib.skill_info(skill).training
        assert (training["phase"], training["steps"]) == ("finetune", 3)
        assert training["dataset_root"] == str(workspace.datasets_dir / skill)
        assert lib.skill_info(skill).base_hash == lib.base_hash()


@pytest.mark.parametrize("multiplier", [{"lettuce": 2}, {"place_lettuce": 0}, {"place_lettuce": 1.5}])
def test_a_bad_episode_multiplier_is_refused(multiplier: dict) -> None:
    with pytest.raises(ValueError, match="episode_multiplier.*not a kitchen skill with a whole number"):
        KitchenPretrainConfig(episode_multiplier=multiplier)


def test_the_base_reads_object_positions_on_the_scale_scenes_vary_them(workspace: KitchenPretrainConfig) -> None:
    """`place_bread` carries the bread tens of cm, while scenes put it within ~2 cm of its place: the
    base standardises each environment dimension by its spread over the episodes' first frames (the
    smallest a dataset has), so a scene's centimetre is not lost in the carry's range. Checked on the
    saved base's normaliser against the parquet files read here."""
    import pandas as pd

    from sim.kitchen import Kitchen

    key = "observation.environment_state"
    frames = {s: pd.read_parquet(next((workspace.datasets_dir / s / "data").rglob("*.parquet")))
              for s in workspace.skills}
    starts = {s: np.stack(df.groupby("episode_index").head(1)[key]) for s, df in frames.items()}
    everything = np.concatenate([np.stack(df[key]) for df in frames.values()])
    _, pre, _ = SkillLibrary(workspace.library).load_policy(["place_bread"])
    std = next(step for step in pre.steps if hasattr(step, "stats")).stats[key]["std"]
    std = np.asarray(std, dtype=float)
    names = Kitchen.environment_state_names()
    x = names.index("bread_bottom.x")
    spread = min(starts[s][:, x].std() for s in workspace.skills if starts[s][:, x].std() > 1e-3)
    assert everything[:, x].std() > 5 * spread  # the carry dominates the frames' std
    assert std[x] == pytest.approx(spread, rel=1e-4)
    z = names.index("bread_bottom.z")  # the same height in every scene's first frame: the frames' std
    assert max(starts[s][:, z].std() for s in workspace.skills) < 1e-3
    assert std[z] == pytest.approx(everything[:, z].std(), rel=0.05)


def test_manifest_tells_a_base_trained_on_other_data(workspace: KitchenPretrainConfig, tmp_path: Path) -> None:
    """Same settings, but place_bread's dataset now holds one episode fewer: the manifest says so."""
    import dataclasses
    import shutil

    from pipeline.convert import ConvertConfig, convert

    other = dataclasses.replace(workspace, datasets_dir=tmp_path / "datasets")
    shutil.copytree(workspace.datasets_dir / "place_cheese", other.datasets_dir / "place_cheese")
    convert("place_bread", sorted((workspace.recordings_dir / "place_bread").glob("*.mcap"))[:1],
            ConvertConfig(datasets_dir=other.datasets_dir, only_success=True))
    differs = manifest_differences(manifest_path(workspace), other)
    assert differs.settings == [] and len(differs.datasets) == 1
    assert differs.datasets[0].startswith("place_bread") and "'episodes': 1" in differs.datasets[0]
    assert manifest_differences(tmp_path / "none.json", workspace) == ManifestDifferences(["no none.json"])


def test_policy_rollouts_report_real_outcomes(workspace: KitchenPretrainConfig) -> None:
    """An (untrained) policy drives the kitchen through the eval stage; outcomes come from the check."""
    policy, pre, post = SkillLibrary(workspace.library).load_policy(["place_bread"])
    result = evaluate(PolicyController(policy, pre, post, "place_bread"), "place_bread", episodes=1, progress=False)
    assert len(result.successes) == 1 and result.successes == [False]
    assert result.steps == [300]


def test_a_policy_with_other_actions_is_refused_with_the_reason(workspace: KitchenPretrainConfig) -> None:
    """A policy trained on another action space (here 10-d, as a Cartesian-command robot's) meets the
    kitchen's 8 joint targets: the rollout says so before the first step instead of failing in the sim."""
    from lerobot.configs.types import FeatureType, PolicyFeature

    policy, pre, post = SkillLibrary(workspace.library).load_policy(["place_bread"])
    policy.config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (10,))}
    with pytest.raises(ValueError, match=r"shape \(10,\), the kitchen takes \(8,\).*make pretrain"):
        evaluate(PolicyController(policy, pre, post, "place_bread"), "place_bread", episodes=1, progress=False)


def test_sim_robot_learns_a_skill(workspace: KitchenPretrainConfig, tmp_path: Path) -> None:
    """The agent's robot: record demonstrations, learn the adapter, register it, execute it."""
    lib_copy = tmp_path / "skills"
    import shutil

    shutil.copytree(workspace.library, lib_copy)
    robot = SimRobot(SimRobotConfig(library=lib_copy, datasets_dir=tmp_path / "datasets",
                                    recordings_dir=tmp_path / "recordings", finetune_steps=3,
                                    finetune_batch_size=4, execute_timeout_steps=20, demo_noise=0.0))
    assert isinstance(robot, Robot)
    assert {s.name: s.origin for s in robot.known_skills()} == {"place_bread": "pretrained",
                                                                "place_cheese": "pretrained"}
    robot.reset_scene("lettuce_sandwich_with_butter")
    result = robot.execute("place_bread")
    assert result.success is False and result.seconds == pytest.approx(20 / 20)
    assert result.recording is not None and result.recording.suffix == ".mcap"
    robot.reset_scene("lettuce_sandwich_with_butter")
    assert robot.human_perform("put the bread on the plate").success
    demos = robot.record_demos("butter_the_bread", "spread some butter on the bread", 2)
    assert demos.n_ok == 3 and len(demos.paths) == 3  # 2 in fresh scenes + the step in the task's scene
    # The last demonstration ran in the task's scene: the bread is buttered there now.
    assert robot.env.kitchen.progress.butter.mean() >= 0.8
    trained = robot.learn_skill("butter_the_bread", "spread some butter on the bread", demos.paths)
    assert trained.ok, trained.error
    assert len(trained.losses) == 3  # the loss curve, for the session view
    entries = {s.name: s for s in robot.known_skills()}
    assert entries["butter_the_bread"].origin == "learned"
    assert entries["butter_the_bread"].description == "spread some butter on the bread"
    assert robot.execute("butter_the_bread").seconds > 0
    assert robot.task_success("lettuce_sandwich_with_butter") is False
    assert robot.task_success("a sandwich nobody defined") is None


def test_bench_skill_table(workspace: KitchenPretrainConfig, tmp_path: Path) -> None:
    """`make bench-skill` on a tiny configuration: both policies pretrained on the same data, one new skill
    learned from one demonstration, every cell from real rollouts; ACT-LoRA's base stays bitwise the same."""
    import dataclasses
    import json

    from pipeline.bench_skill import BenchSkillConfig, bench_skill

    cfg = BenchSkillConfig(out_dir=tmp_path / "bench", pretrain=workspace, lora_base=workspace.library,
                           new_skills=("apply_butter",), demos=1, finetune_steps=2, rollouts=1, workers=1)
    report = bench_skill(cfg)
    assert report["base_unchanged"] is True
    assert set(report["success"]) == {"place_bread", "place_cheese", "apply_butter"}
    for skill, row in report["success"].items():
        new = skill == "apply_butter"
        assert (row["act_lora_before"] is None) == new and (row["act_before"] is None) == new
        assert len(row["act_lora_after"]) == 1 and len(row["act_after"]) == 1
    assert set(report["finetune_seconds"]) == {"act_lora apply_butter", "act apply_butter"}
    assert json.loads((cfg.out_dir / "bench_skill.json").read_text())["success"] == report["success"]
    assert (cfg.out_dir / "act_base" / "config.json").is_file()  # the stock ACT baseline, pretrained here
    act_cfg = dataclasses.replace(workspace, policy_type="act", act_dir=cfg.out_dir / "act_base")
    assert manifest_differences(manifest_path(act_cfg), act_cfg) == ManifestDifferences()  # a second run keeps it
    assert (cfg.out_dir / "act_after_apply_butter" / "model.safetensors").is_file()


def test_bench_skill_refuses_a_base_pretrained_differently(workspace: KitchenPretrainConfig, tmp_path: Path) -> None:
    import dataclasses

    from pipeline.bench_skill import BenchSkillConfig, bench_skill

    cfg = BenchSkillConfig(out_dir=tmp_path / "bench", pretrain=dataclasses.replace(workspace, steps=5),
                           lora_base=workspace.library, rollouts=1, workers=1)
    with pytest.raises(ValueError, match=r"pretrained with a different configuration \(steps\)"):
        bench_skill(cfg)


def test_probe_finds_the_scripted_grasp_on_the_item() -> None:
    """`colada probe`'s measurement: the scripted expert (a controller that grasps the item's centre)
    closes its fingers within millimetres of the leaf and succeeds; other skills are refused."""
    from pipeline.probe import probe_grasps, probe_summary
    from sim.env import KitchenEnv
    from viz.rollout import ExpertController

    env = KitchenEnv("place_lettuce", obs_type="state")
    probes = probe_grasps(ExpertController(env), "place_lettuce", episodes=2, env=env)
    assert [p.success for p in probes] == [True, True]
    assert all(p.step is not None and p.beside_mm < 3.0 for p in probes), probes
    assert probe_summary("place_lettuce", probes).startswith("place_lettuce: 2/2")
    with pytest.raises(ValueError, match="pick-and-place"):
        probe_grasps(ExpertController(env), "slice_cheese", 1, env=env)
    assert all(p.planned_mm is None for p in probes)  # the expert plans no chunk


def test_probe_plans_the_grasp_from_the_experts_states_with_the_shipped_base() -> None:
    """The open-loop half of `colada probe`: fed the scripted expert's states, the shipped base plans the
    lettuce grasp on the leaf (README: within millimetres in scenes where its own closed loop misses),
    and forward kinematics of a joint target is where the TCP goes."""
    from pipeline.evaluate import controller_env, library_controller
    from pipeline.probe import planned_grasp
    from pipeline.skill_library import SHIPPED_LIBRARY

    controller = library_controller(SHIPPED_LIBRARY, "place_lettuce")
    env = controller_env(controller, "place_lettuce")
    env.reset(seed=100_000, options={"skill": "place_lettuce"})
    kitchen = env.kitchen
    np.testing.assert_allclose(kitchen.tcp_position_at(kitchen.joint_state()), kitchen.ee_pose()[0], atol=1e-9)
    planned = planned_grasp(controller, "place_lettuce", 100_000, env)
    assert planned is not None and np.hypot(*planned[:2]) < 8.0, planned


def test_the_shipped_base_makes_the_demos_sandwich_around_the_users_spread(tmp_path: Path) -> None:
    """`make demo`'s first session without its learning: in the demo's scene the shipped adapters do the
    bread, the lettuce and the top slice around the scripted user's spread, each from where the step
    before left the kitchen, and the task's check passes. Until session 12 the lettuce started with the
    fingers still shut from the spatula and failed in every scene."""
    from pipeline.demo import DemoConfig
    from pipeline.skill_library import SHIPPED_LIBRARY

    robot = SimRobot(SimRobotConfig(library=SHIPPED_LIBRARY, datasets_dir=tmp_path / "datasets",
                                    recordings_dir=tmp_path / "recordings", seed=DemoConfig.seed))
    task = "lettuce_sandwich_with_butter"
    robot.reset_scene(task)
    outcomes = {"place_bread": robot.execute("place_bread").success,
                "the user's spread": robot.human_perform("spread butter on it").success}
    for skill in ("place_lettuce", "place_top_bread"):
        outcomes[skill] = robot.execute(skill).success
    assert outcomes == dict.fromkeys(outcomes, True)
    assert robot.task_success(task)


def test_dagger_records_the_policys_states_with_the_experts_labels(workspace: KitchenPretrainConfig,
                                                                     tmp_path: Path) -> None:
    """One DAgger round on the tiny base: the (untrained) adapter drives the arm, the recording holds the
    joints it reached and, as actions, what the scripted expert commands in that scene at each step; the
    failed rollout is kept as a dataset of its own, and the adapter is trained again on both datasets."""
    import dataclasses
    import shutil

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from pipeline.dagger import DaggerConfig, corrections_root, run_dagger
    from pipeline.train import DatasetError
    from sim.env import KitchenEnv
    from sim.experts import make_expert

    skill = "place_bread"
    shutil.copytree(workspace.library, tmp_path / "skills")
    shutil.copytree(workspace.datasets_dir / skill, tmp_path / "datasets" / skill)
    lib = SkillLibrary(tmp_path / "skills")
    weights = lib.skill_dir(skill) / "adapter_model.safetensors"
    base, adapter = lib.base_hash(), weights.read_bytes()
    cfg = DaggerConfig(skill=skill, library=lib.root, episodes=1, steps=2, batch_size=4,
                       recordings_dir=tmp_path / "recordings", datasets_dir=tmp_path / "datasets")
    with pytest.raises(DatasetError, match=r"No LeRobot dataset at .*nowhere.place_bread"):
        run_dagger(dataclasses.replace(cfg, datasets_dir=tmp_path / "nowhere"))
    assert not (tmp_path / "recordings").exists()  # refused before recording anything
    (done,) = run_dagger(cfg)
    assert done.rollouts == 1 and done.rollout_successes == 0 and len(done.training.losses) == 2

    corrections = corrections_root(cfg)
    assert len(list((tmp_path / "recordings" / "dagger" / skill).glob("episode_*.mcap"))) == 1
    corrected = LeRobotDataset(f"local/{skill}", root=corrections)
    assert not corrected.meta.camera_keys  # the base reads no camera: the kitchen rendered none
    frames = corrected.hf_dataset.with_format("numpy")
    labels, reached = np.stack(frames["action"]), np.stack(frames["observation.state"])
    env = KitchenEnv(skill, obs_type="state")
    obs, _ = env.reset(seed=cfg.seed)
    expert = make_expert(skill, env.kitchen, seed=cfg.seed)
    wanted, expert_states = [], []
    for _ in labels:
        expert_states.append(obs["agent_pos"])
        wanted.append(expert.act())
        obs, *_ = env.step(wanted[-1])
    np.testing.assert_allclose(labels, np.array(wanted), atol=1e-5)  # the expert's actions in that scene
    assert np.abs(reached - np.array(expert_states)).max() > 0.05  # at the joints the policy reached
    assert (corrections / "meta" / "info.json").is_file()
    info = lib.skill_info(skill)
    assert info.dataset["extra"][0]["path"] == str(corrections) and info.dataset["extra"][0]["episodes"] == 1
    assert info.training["phase"] == "finetune" and weights.read_bytes() != adapter  # retrained ...
    assert lib.base_hash() == base  # ... on the base as it was
