"""Train stage: real pretraining + fine-tuning on tiny datasets; bitwise zero forgetting; bad input."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import torch
from fixtures_policy import NEW_SKILLS, PRETRAIN_SKILLS, TINY_POLICY_KWARGS, make_skill_dataset, robot_features, skill_datasets  # noqa: F401
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.factory import make_pre_post_processors

from pipeline.skill_library import SkillLibrary
from pipeline.train import DatasetError, FinetuneConfig, PretrainConfig, finetune, pretrain

TINY = {**TINY_POLICY_KWARGS, "dropout": 0.0}


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory, skill_datasets):  # noqa: F811
    lib_root = tmp_path_factory.mktemp("lib") / "skills"
    pretrain(PretrainConfig(dataset_roots=[skill_datasets / s for s in PRETRAIN_SKILLS], library=lib_root,
                            policy=TINY, steps=3, batch_size=8))
    return SkillLibrary(lib_root)


def fixed_inputs(dataset_root: Path, pre) -> dict:
    ds = LeRobotDataset(f"local/{dataset_root.name}", root=dataset_root)
    batch = pre(torch.utils.data.default_collate([ds[0], ds[len(ds) - 1]]))
    batch.pop("task")
    return batch


def chunks(policy, batch) -> dict[str, torch.Tensor]:
    out = {}
    for skill in policy.skill_names:
        policy.set_skill(skill)
        out[skill] = policy.predict_action_chunk(batch)
    return out


def snapshot(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


def test_zero_forgetting_bitwise_after_two_new_skills(pretrained, skill_datasets, tmp_path):  # noqa: F811
    lib = SkillLibrary(tmp_path / "skills")
    shutil.copytree(pretrained.root, lib.root)
    policy, pre, _ = lib.load_policy()
    assert policy.skill_names == sorted(PRETRAIN_SKILLS)
    batch = fixed_inputs(skill_datasets / "pick_cup", pre)
    before, base_before = chunks(policy, batch), lib.base_hash()

    results = {}
    for skill in NEW_SKILLS:
        results[skill] = finetune(FinetuneConfig(skill=skill, datasets_dir=skill_datasets, library=lib.root,
                                                 steps=6, batch_size=8, lr=1e-2))
        assert results[skill].final_loss < results[skill].first_loss  # the new adapter learns

    policy, pre, _ = lib.load_policy()
    assert policy.skill_names == sorted({**PRETRAIN_SKILLS, **NEW_SKILLS})
    after = chunks(policy, batch)
    for skill in PRETRAIN_SKILLS:
        assert torch.equal(after[skill], before[skill]), f"pretrained skill {skill} changed"
    assert lib.base_hash() == base_before == policy.base_hash()
    assert not torch.equal(after["pour_pepper"], after["apply_butter"])
    info = lib.skill_info("pour_pepper")
    assert info.dataset["episodes"] == 2 and info.training["steps"] == 6 and info.training["seconds"] > 0
    assert info.description == NEW_SKILLS["pour_pepper"] and info.base_hash == base_before


def test_stock_act_full_finetuning_forgets(skill_datasets, tmp_path):  # noqa: F811
    """The baseline (policy_type="act"): the same check shows the pretrained skills' actions change."""
    base, tuned = tmp_path / "act_base", tmp_path / "act_tuned"
    pretrain(PretrainConfig(dataset_roots=[skill_datasets / s for s in PRETRAIN_SKILLS], policy_type="act",
                            output_dir=base, policy=TINY, steps=2, batch_size=8))
    policy = ACTPolicy.from_pretrained(base)
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(base))
    batch = fixed_inputs(skill_datasets / "pick_cup", pre)
    before = policy.predict_action_chunk(batch)
    finetune(FinetuneConfig(skill="pour_pepper", datasets_dir=skill_datasets, policy_type="act",
                            base_dir=base, output_dir=tuned, steps=2, batch_size=8))
    after = ACTPolicy.from_pretrained(tuned).predict_action_chunk(batch)
    assert not torch.equal(after, before)


def test_bad_datasets_and_names_are_clear_errors_and_leave_the_library_unchanged(pretrained, skill_datasets, tmp_path):  # noqa: F811
    before = snapshot(pretrained.root)
    with pytest.raises(ValueError, match=r"env_std_from must be one of \('scenes', 'frames'\), got 'all'"):
        PretrainConfig(dataset_roots=[skill_datasets / "pick_cup"], env_std_from="all")
    with pytest.raises(DatasetError, match=r"No LeRobot dataset at .*no_such_skill.*datasets in .*apply_butter"):
        finetune(FinetuneConfig(skill="no_such_skill", datasets_dir=skill_datasets, library=pretrained.root))

    odd = tmp_path / "datasets"
    make_skill_dataset(odd / "other_env", "wipe the table", seed=9, n_frames=12, env_dim=5)
    with pytest.raises(DatasetError, match=r"observation.environment_state: shape \(5,\) != base \(7,\)"):
        finetune(FinetuneConfig(skill="other_env", datasets_dir=odd, library=pretrained.root, steps=1))
    make_skill_dataset(odd / "small_images", "wipe the table", seed=9, n_frames=12, image_size=16)
    with pytest.raises(DatasetError, match=r"observation.images.front: shape \(3, 16, 16\) != base \(3, 32, 32\)"):
        finetune(FinetuneConfig(skill="small_images", datasets_dir=odd, library=pretrained.root, steps=1))

    empty = odd / "empty"
    LeRobotDataset.create("local/empty", fps=20, features=robot_features(), root=empty, use_videos=False).finalize()
    with pytest.raises(DatasetError, match=r"is empty \(0 episodes\)"):
        finetune(FinetuneConfig(skill="empty", datasets_dir=odd, library=pretrained.root, steps=1))

    with pytest.raises(DatasetError, match=r"share its task 'pour the pepper'.*apply_butter \('apply butter on the bread'\)"):
        finetune(FinetuneConfig(skill="pour_pepper", datasets_dir=skill_datasets, library=pretrained.root, steps=1,
                                extra_dataset_roots=(skill_datasets / "apply_butter",)))
    with pytest.raises(ValueError, match="extra_dataset_roots is for act_lora adapters"):
        finetune(FinetuneConfig(skill="pour_pepper", datasets_dir=skill_datasets, policy_type="act", steps=1,
                                extra_dataset_roots=(skill_datasets / "pour_pepper",)))
    with pytest.raises(DatasetError, match=r"No LeRobot dataset at .*nowhere"):
        finetune(FinetuneConfig(skill="pour_pepper", datasets_dir=skill_datasets, library=pretrained.root, steps=1,
                                extra_dataset_roots=(tmp_path / "nowhere",)))

    for bad in ("../x", "a/b", "_base"):
        with pytest.raises(ValueError, match="Invalid skill name"):
            finetune(FinetuneConfig(skill=bad, datasets_dir=skill_datasets, library=pretrained.root, steps=1))
    assert snapshot(pretrained.root) == before
