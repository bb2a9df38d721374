"""Skill library: adapters on disk, base hash checks, hot swap, atomic and locked writes, Hub push/pull."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from fixtures_policy import PRETRAIN_SKILLS, TINY_POLICY_KWARGS, skill_datasets  # noqa: F401
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

import pipeline.skill_library as skill_library
from lerobot_policy_act_lora import ActLoraPolicy
from pipeline.skill_library import SkillLibrary, SkillLibraryError, time_skill_switch
from pipeline.train import make_policy_config

OFFLINE_ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}


def build_library(root: Path, dataset_root: Path, seed: int = 0) -> tuple[SkillLibrary, ActLoraPolicy, dict]:
    """A library with a random tiny base and one random (non-zero) adapter per pretraining skill."""
    ds = LeRobotDataset(f"local/{dataset_root.name}", root=dataset_root)
    config = make_policy_config(ds.meta, "act_lora", {**TINY_POLICY_KWARGS, "dropout": 0.0}, "cpu")
    config.skills = dict(PRETRAIN_SKILLS)
    torch.manual_seed(seed)
    policy = ActLoraPolicy(config)
    for name, p in policy.named_parameters():
        if ".lora_B." in name:
            with torch.no_grad():
                p.normal_(0, 0.3)
    pre, post = make_pre_post_processors(config, dataset_stats=ds.meta.stats)
    lib = SkillLibrary(root)
    lib.save_base(policy, pre, post)
    for skill in PRETRAIN_SKILLS:
        lib.register_skill(policy, skill, dataset={"path": str(dataset_root), "episodes": 2})
    batch = pre(torch.utils.data.default_collate([ds[0], ds[5]]))
    batch.pop("task")
    return lib, policy.eval(), batch


def snapshot(root: Path) -> dict[str, str]:
    """Relative path -> content hash of every file in the library except the lock file."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"
    }


@pytest.fixture()
def library(tmp_path, skill_datasets):  # noqa: F811
    return build_library(tmp_path / "skills", skill_datasets / "pick_cup")


def test_layout_metadata_and_bitwise_roundtrip(library):
    lib, policy, batch = library
    assert lib.list_skills() == sorted(PRETRAIN_SKILLS)
    assert (lib.base_dir / "model.safetensors").is_file() and (lib.base_dir / "config.json").is_file()
    for skill, task in PRETRAIN_SKILLS.items():
        folder = lib.skill_dir(skill)
        assert {"adapter_model.safetensors", "adapter_config.json", "skill.json"} <= {p.name for p in folder.iterdir()}
        info = lib.skill_info(skill)
        assert (info.skill, info.description, info.base_hash) == (skill, task, policy.base_hash())
        assert info.dataset["episodes"] == 2 and info.evaluation is None and info.created
    assert lib.record_evaluation("pick_cup", {"success_rate": 0.5}).evaluation["success_rate"] == 0.5

    loaded, _, _ = lib.load_policy()
    assert loaded.base_hash() == lib.base_hash() == policy.base_hash()
    for skill in PRETRAIN_SKILLS:
        policy.set_skill(skill)
        loaded.set_skill(skill)
        assert torch.equal(loaded.predict_action_chunk(batch), policy.predict_action_chunk(batch))


def test_hot_swap_without_disk_and_under_5ms(library, monkeypatch):
    lib, _, batch = library
    policy, _, _ = lib.load_policy()
    outputs = {}
    monkeypatch.setattr(skill_library, "load_file", lambda *a, **k: pytest.fail("hot swap read the disk"))
    for skill in policy.skill_names:
        policy.set_skill(skill)
        outputs[skill] = policy.predict_action_chunk(batch)
    assert not torch.equal(*outputs.values())
    switch_s = time_skill_switch(policy, policy.skill_names)
    print(f"hot swap: {1e3 * switch_s:.3f} ms per switch")
    assert switch_s < 5e-3
    policy.set_skill("pick_cup")
    assert torch.equal(policy.predict_action_chunk(batch), outputs["pick_cup"])


def test_adapter_on_another_base_is_refused(library, tmp_path, skill_datasets):  # noqa: F811
    lib, _, _ = library
    other, other_policy, _ = build_library(tmp_path / "other", skill_datasets / "pick_cup", seed=1)
    with pytest.raises(SkillLibraryError, match=rf"{lib.base_hash()[:12]}.*{other.base_hash()[:12]}"):
        lib.attach_skill(other_policy, "pick_cup")
    before = snapshot(lib.root)
    with pytest.raises(SkillLibraryError, match="refusing to register"):
        lib.register_skill(other_policy, "pick_cup")
    assert snapshot(lib.root) == before
    with pytest.raises(SkillLibraryError, match="refusing to replace"):
        lib.save_base(other_policy, *make_pre_post_processors(other_policy.config))
    assert snapshot(lib.root) == before


def test_corrupt_adapter_file_is_a_clear_error(library):
    lib, _, _ = library
    path = lib.skill_dir("open_drawer") / "adapter_model.safetensors"
    path.write_bytes(path.read_bytes()[:100])
    before = snapshot(lib.root)
    with pytest.raises(SkillLibraryError, match=r"adapter_model.safetensors of skill 'open_drawer' is corrupt"):
        lib.load_policy()
    policy, _, _ = lib.load_policy(["pick_cup"])  # the others still load
    assert policy.skill_names == ["pick_cup"]
    assert snapshot(lib.root) == before


@pytest.mark.parametrize("bad", ["../x", "a/b", "", ".hidden", "_base", "Up", "x" * 65])
def test_skill_names_with_path_characters_are_refused(library, bad):
    lib, policy, _ = library
    before = snapshot(lib.root)
    with pytest.raises(ValueError, match="Invalid skill name"):
        policy.add_skill(bad, f"task {bad}")
    with pytest.raises(ValueError, match="Invalid skill name"):
        lib.register_skill(policy, bad)
    assert snapshot(lib.root) == before


def test_exception_mid_write_leaves_library_unchanged(library, monkeypatch):
    lib, policy, _ = library
    policy.add_skill("pour_pepper", "pour the pepper")
    before = snapshot(lib.root)

    def save_half_then_fail(tensors, filename, metadata=None):
        Path(filename).write_bytes(b"half an adapter")
        raise OSError("disk full (injected)")

    monkeypatch.setattr(skill_library, "save_file", save_half_then_fail)
    with pytest.raises(OSError, match="injected"):
        lib.register_skill(policy, "pour_pepper")
    assert snapshot(lib.root) == before
    assert not list(lib.root.glob(".tmp-*"))
    monkeypatch.undo()
    lib.register_skill(policy, "pour_pepper")  # lock was released
    assert "pour_pepper" in lib.list_skills()


SUBPROCESS_REGISTER = textwrap.dedent(
    """
    import os, sys, time, signal, torch
    from pathlib import Path
    import pipeline.skill_library as sl
    lib = sl.SkillLibrary(sys.argv[1])
    skills, mode, go = sys.argv[2].split(","), sys.argv[3], Path(sys.argv[4])
    policy, _, _ = lib.load_base()
    torch.manual_seed(os.getpid())
    for skill in skills:
        policy.add_skill(skill, "task of " + skill)
        for p in policy.adapter_parameters(skill).values():
            torch.nn.init.normal_(p, 0, 0.3)
    if mode == "kill":
        real = sl.save_file
        def save_and_die(tensors, filename, metadata=None):
            real(tensors, filename, metadata)
            with open(filename, "r+b") as f:
                f.truncate(64)  # a half-written file, then the process dies
            os.kill(os.getpid(), signal.SIGKILL)
        sl.save_file = save_and_die
    while not go.exists():
        time.sleep(0.01)
    for skill in skills:
        lib.register_skill(policy, skill)
        torch.save(policy.adapter_state_dict(skill), Path(sys.argv[1]).parent / f"{skill}-{os.getpid()}.pt")
    """
)


def _spawn(lib: SkillLibrary, skill: str, mode: str, go: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", SUBPROCESS_REGISTER, str(lib.root), skill, mode, str(go)],
        env=OFFLINE_ENV, cwd=Path(__file__).parents[1], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_process_killed_mid_write_leaves_library_unchanged(library, tmp_path):
    lib, _, _ = library
    before = snapshot(lib.root)
    go = tmp_path / "go"
    go.touch()
    proc = _spawn(lib, "pour_pepper", "kill", go)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL, err[-2000:]
    assert list(lib.root.glob(".tmp-pour_pepper-*"))  # the dead writer's half-written folder...
    assert lib.list_skills() == sorted(PRETRAIN_SKILLS)  # ...is invisible to readers
    lib.record_evaluation("pick_cup", {"ok": True})  # the next writer gets the lock and cleans up
    assert not list(lib.root.glob(".tmp-*"))
    after = snapshot(lib.root)
    assert {k: v for k, v in after.items() if "pick_cup/skill.json" not in k} == {
        k: v for k, v in before.items() if "pick_cup/skill.json" not in k
    }


def test_two_concurrent_registrations(library, tmp_path):
    """Two processes register at the same moment: each its own skill, and both the same skill "wipe"."""
    lib, _, _ = library
    go = tmp_path / "go"
    procs = [_spawn(lib, skills, "ok", go) for skills in ("pour_pepper,wipe", "apply_butter,wipe")]
    go.touch()  # start both writers at once
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    assert lib.list_skills() == sorted([*PRETRAIN_SKILLS, "pour_pepper", "apply_butter", "wipe"])
    assert not list(lib.root.glob(".tmp-*"))
    policy, _, _ = lib.load_policy()
    for skill in ("pour_pepper", "apply_butter"):
        saved = torch.load(next(tmp_path.glob(f"{skill}-*.pt")))
        assert all(torch.equal(saved[k], v) for k, v in policy.adapter_state_dict(skill).items())
    # Both wrote "wipe": the library holds exactly one of the two adapters, whole.
    wipe = policy.adapter_state_dict("wipe")
    candidates = [torch.load(p) for p in tmp_path.glob("wipe-*.pt")]
    assert len(candidates) == 2
    assert sum(all(torch.equal(c[k], v) for k, v in wipe.items()) for c in candidates) == 1


def test_push_uploads_the_adapter_alone_and_pull_checks_the_base(library, tmp_path, monkeypatch, skill_datasets):  # noqa: F811
    """The Hub is faked at the network boundary only: HfApi.create_repo/upload_folder and snapshot_download."""
    lib, _, _ = library
    hub: dict[str, Path] = {}

    class RepoUrl:
        def __init__(self, repo_id):
            self.repo_id = repo_id

    def fake_create_repo(self, repo_id, private=None, exist_ok=False, **kw):
        return RepoUrl(repo_id)

    def fake_upload_folder(self, repo_id, folder_path, **kw):
        dest = tmp_path / "hub" / repo_id
        shutil.copytree(folder_path, dest, dirs_exist_ok=True)
        hub[repo_id] = dest

    monkeypatch.setattr(skill_library.HfApi, "create_repo", fake_create_repo)
    monkeypatch.setattr(skill_library.HfApi, "upload_folder", fake_upload_folder)
    monkeypatch.setattr(skill_library, "snapshot_download", lambda repo_id, **kw: str(hub[repo_id]))

    lib.push_skill("pick_cup", "me/colada-pick-cup", base_repo_id="me/colada-base")
    uploaded = {p.name for p in hub["me/colada-pick-cup"].iterdir()}
    assert uploaded == {"adapter_model.safetensors", "adapter_config.json", "skill.json", "README.md"}
    card = (hub["me/colada-pick-cup"] / "README.md").read_text()
    assert lib.base_hash() in card and "base_model: me/colada-base" in card

    robot2 = SkillLibrary(tmp_path / "robot2")  # another robot with the same base
    shutil.copytree(lib.base_dir, robot2.base_dir)
    info = robot2.pull_skill("me/colada-pick-cup")
    assert info.base_hash == lib.base_hash() and robot2.list_skills() == ["pick_cup"]
    mine, _, _ = lib.load_policy(["pick_cup"])
    theirs, _, _ = robot2.load_policy()
    assert all(torch.equal(a, b) for a, b in zip(mine.adapter_state_dict("pick_cup").values(),
                                                 theirs.adapter_state_dict("pick_cup").values()))

    other, _, _ = build_library(tmp_path / "other", skill_datasets / "pick_cup", seed=1)
    before = snapshot(other.root)
    with pytest.raises(SkillLibraryError, match=rf"{lib.base_hash()[:12]}.*{other.base_hash()[:12]}"):
        other.pull_skill("me/colada-pick-cup", skill="pick_cup_2")
    assert snapshot(other.root) == before
