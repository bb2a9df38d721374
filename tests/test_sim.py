"""The kitchen: experts succeed, success checks are honest, seeds reproduce, bad input is refused.
Everything runs the real MuJoCo sim."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sim
from sim.bench import expert_episode
from sim.env import KitchenEnv
from sim.experts import PLACE_ITEMS, make_expert, plan_skill
from sim.kitchen import InvalidActionError, Kitchen, yaw_of
from sim.skills import PLACE_TOLERANCE, SKILLS, UnknownSkillError, get_skill
from sim.tasks import TASKS, expert_controller, run_task

# For each skill, the expert of a skill that shares its objects or tools: doing that instead must fail.
WRONG_SKILL = {
    "place_bread": "place_top_bread", "place_cheese": "slice_cheese", "place_lettuce": "place_tomato",
    "place_tomato": "place_lettuce", "place_top_bread": "press_sandwich", "apply_butter": "press_sandwich",
    "pour_pepper": "apply_butter", "slice_cheese": "place_cheese", "push_plate": "press_sandwich",
    # Not apply_butter: its spread sets the blade down on the bottom slice, so on a closed sandwich it
    # presses the top slice down for two seconds, which is a press.
    "press_sandwich": "push_plate",
}


@pytest.fixture(scope="module")
def kitchen() -> Kitchen:
    k = Kitchen()
    yield k
    k.close()


@pytest.mark.parametrize("skill", list(SKILLS))
def test_expert_succeeds(kitchen: Kitchen, skill: str) -> None:
    for seed in (11, 12):
        ok, steps = expert_episode(skill, seed, kitchen)
        assert ok, f"{skill} expert failed on seed {seed}"
        assert steps < SKILLS[skill].max_steps


@pytest.mark.parametrize("skill", list(SKILLS))
def test_environment_state_is_still_while_the_robot_is(kitchen: Kitchen, skill: str) -> None:
    """With the arm holding still, no object moves after the first second: a parked tool falling through
    the table would turn its height into a clock in every dataset's `observation.environment_state`."""
    spec = SKILLS[skill]
    kitchen.reset(3, skill, spec.preconditions)
    hold = kitchen.joint_state()
    for _ in range(20):
        kitchen.step(hold)
    before = kitchen.environment_state()
    for _ in range(60):
        kitchen.step(hold)
    moved = np.abs(kitchen.environment_state() - before)
    names = Kitchen.environment_state_names()
    assert moved.max() < 1e-3, f"{skill}: moving with the robot still: " + ", ".join(
        f"{names[i]} by {moved[i]:.3f}" for i in np.flatnonzero(moved >= 1e-3))


@pytest.mark.parametrize("skill", list(SKILLS))
def test_do_nothing_fails(kitchen: Kitchen, skill: str) -> None:
    spec = SKILLS[skill]
    kitchen.reset(3, skill, spec.preconditions)
    hold = kitchen.joint_state()
    for _ in range(spec.max_steps):
        kitchen.step(hold)
        assert not spec.success(kitchen), f"{skill} counted as done by a robot that did nothing"


@pytest.mark.parametrize("skill", list(SKILLS))
def test_wrong_skill_expert_fails(kitchen: Kitchen, skill: str) -> None:
    spec, wrong = SKILLS[skill], WRONG_SKILL[skill]
    kitchen.reset(4, skill, spec.preconditions)
    kitchen.begin_skill(wrong)  # the robot picks the wrong skill (and its tool)
    expert = make_expert(wrong, kitchen, seed=4)
    for _ in range(spec.max_steps):
        kitchen.step(expert.act())
        assert not spec.success(kitchen), f"{skill} counted as done after {wrong}"


@pytest.mark.parametrize("tool_skill", ["apply_butter", "slice_cheese", "pour_pepper"])
def test_the_skill_after_a_tool_skill_starts_as_a_fresh_scene_does(kitchen: Kitchen, tool_skill: str) -> None:
    """After a skill done with a tool, the next skill (no tool) sees the hand and the put-back tool as
    a fresh scene shows them: fingers open, the tool resting where it is parked, the spatula clean.
    They were shut on the absent handle and the spatula floated above its place, loaded: states no
    demonstration starts from (`make demo`'s place_lettuce failed after apply_butter on every seed)."""
    tool = SKILLS[tool_skill].tool
    ok, _ = expert_episode(tool_skill, 3, kitchen)
    assert ok, f"{tool_skill} expert failed on seed 3"
    kitchen.begin_skill("place_lettuce")
    names = Kitchen.environment_state_names()
    dims = [i for i, n in enumerate(names) if n.startswith(f"{tool}.") or n == "spatula_loaded"]
    chained = kitchen.joint_state(), kitchen.environment_state()[dims]
    kitchen.reset(3, "place_lettuce", ())
    fresh = kitchen.joint_state(), kitchen.environment_state()[dims]
    np.testing.assert_allclose(chained[0], fresh[0], atol=1e-3, err_msg=f"arm and fingers after {tool_skill}")
    np.testing.assert_allclose(chained[1], fresh[1], atol=1e-3,
                               err_msg=f"{', '.join(names[i] for i in dims)} after {tool_skill}")


def test_success_checks_see_the_effect(kitchen: Kitchen) -> None:
    """Each check passes on the state its skill leaves (so the failures above are not vacuous)."""
    for name, spec in SKILLS.items():
        kitchen.reset(5, None, (*spec.preconditions, name))
        kitchen.begin_skill(name)
        kitchen.settle(20)
        assert spec.success(kitchen), name


def test_same_seed_same_episode() -> None:
    runs = []
    for _ in range(2):
        env = KitchenEnv("apply_butter")
        obs, _ = env.reset(seed=7)
        expert = make_expert("apply_butter", env.kitchen, seed=7)
        for _ in range(40):
            obs, *_ = env.step(expert.act())
        runs.append(obs)
        env.close()
    np.testing.assert_array_equal(runs[0]["environment_state"], runs[1]["environment_state"])
    for cam in Kitchen.camera_names:
        np.testing.assert_array_equal(runs[0]["pixels"][cam], runs[1]["pixels"][cam])


def test_seeds_randomise_the_layout(kitchen: Kitchen) -> None:
    layouts = []
    for seed in (0, 1):
        kitchen.reset(seed, "place_bread")
        layouts.append(kitchen.environment_state())
    assert np.abs(layouts[0] - layouts[1]).max() > 0.005


def test_practice_scenes_cover_the_optional_preconditions() -> None:
    """place_lettuce practised alone meets buttered and plain bread, with and without cheese under it,
    always on a placed bread a few millimetres off the plate's centre, as tasks leave it."""
    env = KitchenEnv("place_lettuce", obs_type="state")
    buttered, cheese, offsets = set(), set(), []
    for seed in range(12):
        env.reset(seed=seed)
        k = env.kitchen
        assert k.on_plate("bread_bottom")
        buttered.add(bool(k.progress.butter.all()))
        cheese.add(k.on_plate("cheese_slice"))
        offsets.append(np.linalg.norm(k.object_pose("bread_bottom")[0][:2] - k.plate_center()[:2]))
        assert env.skill.scene_preconditions(seed) == env.skill.scene_preconditions(seed)
    env.close()
    assert buttered == {True, False} and cheese == {True, False}
    assert 0.001 < max(offsets) < PLACE_TOLERANCE


def test_scripted_spread_leaves_the_bread_on_the_plate() -> None:
    """The spatula is set down on the bread, not beside it: with a demonstrator's 2 mm noise the old
    stroke, lowered beside the bread, caught its side and pushed it (21 mm on seed 0 here, 11 cm in the
    scene of `make demo`)."""
    env = KitchenEnv("apply_butter", obs_type="state")
    for seed in range(6):
        env.reset(seed=seed)
        k = env.kitchen
        start = k.object_pose("bread_bottom")[0][:2].copy()
        expert = make_expert("apply_butter", k, seed=seed, noise=0.002)
        while not expert.done:
            k.step(expert.act())
        moved = np.linalg.norm(k.object_pose("bread_bottom")[0][:2] - start)
        assert env.skill.success(k), f"seed {seed}: coverage {k.progress.butter.mean():.2f}"
        assert moved < 0.010, f"seed {seed}: the spread pushed the bread {1000 * moved:.0f} mm"
    env.close()


def test_env_spaces_and_state_mode() -> None:
    env = gym.make(sim.ENV_ID, skill="place_cheese")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert set(obs["pixels"]) == {"front", "top", "wrist"}
    assert obs["pixels"]["front"].shape == (96, 96, 3) and obs["pixels"]["front"].dtype == np.uint8
    assert obs["agent_pos"].shape == (8,) and info["is_success"] is False
    env.close()
    state_env = gym.make(sim.ENV_ID, skill="place_cheese", obs_type="state")
    obs, _ = state_env.reset(seed=0)
    assert "pixels" not in obs and state_env.observation_space.contains(obs)


def test_unknown_skill_lists_the_skills() -> None:
    with pytest.raises(UnknownSkillError) as error:
        gym.make(sim.ENV_ID, skill="make_coffee")
    for name in SKILLS:
        assert name in str(error.value)
    with pytest.raises(UnknownSkillError):
        get_skill("../x")


@pytest.mark.parametrize("bad", [np.zeros(7), np.zeros((2, 8)), np.full(8, np.nan), np.r_[np.zeros(7), np.inf]])
def test_bad_action_is_refused_and_sim_stays_usable(bad: np.ndarray) -> None:
    env = KitchenEnv("place_bread", obs_type="state")
    obs, _ = env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step(bad)
    np.testing.assert_array_equal(env.kitchen.joint_state(), obs["agent_pos"])
    obs, _, _, _, info = env.step(obs["agent_pos"])
    assert np.all(np.isfinite(obs["agent_pos"])) and info["skill"] == "place_bread"


def _bread_region_change(kitchen: Kitchen, effect: str, camera: str = "top") -> float:
    kitchen.reset(2, None, ("place_bread", "place_lettuce", "place_tomato") if effect == "pour_pepper"
                  else ("place_bread",))
    before = kitchen.render(camera).astype(int)
    kitchen.apply_effect(effect)
    kitchen.settle(10)
    return float(np.abs(kitchen.render(camera).astype(int) - before).sum(-1).astype(bool).mean())


@pytest.mark.parametrize("effect", ["apply_butter", "pour_pepper", "slice_cheese"])
def test_progress_is_visible_in_the_images(kitchen: Kitchen, effect: str) -> None:
    """Butter, pepper and the cut change what the top camera sees."""
    assert _bread_region_change(kitchen, effect) > 0.001


@pytest.mark.parametrize("task", list(TASKS))
def test_task_episode_carries_state_over(task: str) -> None:
    env = KitchenEnv(TASKS[task][0], obs_type="state")
    result = run_task(env, task, expert_controller(seed=1), seed=1)
    assert result.task_success, (task, result.success)
    assert env.kitchen.on_plate("bread_top") and env.kitchen.on_plate("bread_bottom")


def test_lerobot_env_plugin() -> None:
    """`--env.type=colada` resolves through LeRobot's own plugin discovery and factory."""
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.factory import make_env
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    config = EnvConfig.get_choice_class("colada")(task="pour_pepper")
    vec = make_env(config, n_envs=1)["colada"][0]
    obs, _ = vec.reset(seed=[0])
    assert obs["pixels"]["wrist"].shape == (1, 96, 96, 3)
    assert vec.call("task_description")[0] == SKILLS["pour_pepper"].description
    obs, _, _, _, info = vec.step(obs["agent_pos"])
    assert "is_success" in info
    vec.close()


@pytest.mark.parametrize("skill", ["place_bread", "place_top_bread", "place_lettuce"])
def test_expert_grasp_turns_with_the_item_without_jumps(kitchen: Kitchen, skill: str) -> None:
    """The demonstrated grasp is a continuous function of the item's yaw. A two-finger hand looks the
    same turned by pi, and the expert once wrapped the crossed finger axis into [-pi/2, pi/2): the
    wrist then flipped by pi whenever the bread's yaw changed sign, and the policy learning from those
    demonstrations averaged the two wrist angles into grasps far off the bread."""
    pairs = []
    for seed in range(1000, 1040):
        kitchen.reset(seed, skill, get_skill(skill).preconditions)
        item_yaw = yaw_of(kitchen.object_pose(PLACE_ITEMS[skill])[1])
        grasp = plan_skill(skill, kitchen, np.random.default_rng(0))[1].rotation  # the descent onto the item
        pairs.append((item_yaw, np.arctan2(grasp[1, 0], grasp[0, 0])))  # the hand's x axis, full circle
    pairs.sort()
    turns = np.diff([g for _, g in pairs])
    jumps = np.abs((turns + np.pi) % (2 * np.pi) - np.pi)
    item_steps = np.diff([y for y, _ in pairs])
    assert jumps.max() < 0.2 + item_steps.max(), (np.degrees(jumps.max()), np.degrees(item_steps.max()))
