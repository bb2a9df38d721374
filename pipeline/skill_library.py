"""The skill library on disk: one shared ACT-LoRA base and one LoRA adapter per skill (data, not code).

Layout (default root `skills/`):

    skills/_base/            the shared base, stored once: LeRobot config.json (no skills),
                             model.safetensors (base weights, stock ACT names), pre/post-processors,
                             base.json (content hash, creation info)
    skills/<skill>/          adapter_model.safetensors + adapter_config.json (peft format), skill.json
    skills/.lock             held while anything is written, so concurrent fine-tunes cannot corrupt it

Every write goes to a temporary folder inside the library and is renamed into place under the lock:
a crash leaves the library as it was (stale temporary folders of dead processes are removed later).
An adapter only loads onto the base whose content hash it was trained on.
"""

from __future__ import annotations

import copy
import datetime as dt
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from filelock import FileLock
from huggingface_hub import HfApi, ModelCard, ModelCardData, snapshot_download
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.import_utils import register_third_party_plugins
from peft import LoraConfig
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from lerobot_policy_act_lora import ActLoraConfig, ActLoraPolicy, hash_state_dict, validate_skill_name

BASE_DIR = "_base"
ADAPTER_WEIGHTS = "adapter_model.safetensors"
ADAPTER_CONFIG = "adapter_config.json"
SKILL_META = "skill.json"
BASE_META = "base.json"
MODEL_WEIGHTS = "model.safetensors"
LOCK_FILE = ".lock"
TMP_PREFIX = ".tmp-"
# The pretrained kitchen library committed with the project (made by `make pretrain`).
SHIPPED_LIBRARY = Path(__file__).resolve().parent.parent / "policies" / "pretrained" / "kitchen"
FORMAT_VERSION = 1


class SkillLibraryError(RuntimeError):
    """A skill-library operation was refused; the message names the input and the problem."""


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class SkillInfo:
    """What skill.json holds about one registered skill."""

    skill: str
    description: str
    base_hash: str
    dataset: dict[str, Any] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    adapter: dict[str, Any] = field(default_factory=dict)
    evaluation: dict[str, Any] | None = None
    created: str = ""
    format_version: int = FORMAT_VERSION


class SkillLibrary:
    """Read and write the skill library rooted at `root` (created on first write)."""

    def __init__(self, root: str | Path = "skills", lock_timeout_s: float = 600.0):
        self.root = Path(root)
        self.lock_timeout_s = lock_timeout_s

    # ----- paths, locking, atomic writes -------------------------------------------------------
    @property
    def base_dir(self) -> Path:
        return self.root / BASE_DIR

    def skill_dir(self, skill: str) -> Path:
        return self.root / validate_skill_name(skill)

    def _lock(self) -> FileLock:
        self.root.mkdir(parents=True, exist_ok=True)
        return FileLock(str(self.root / LOCK_FILE), timeout=self.lock_timeout_s)

    def _new_tmp_dir(self, name: str) -> Path:
        self.root.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{name}-{os.getpid()}-", dir=self.root))

    @contextmanager
    def _staged(self, name: str, final: Path) -> Iterator[Path]:
        """A temporary folder to write `name` into: swapped in for `final` when the block succeeds,
        removed when it fails (so nothing is ever half-written)."""
        tmp = self._new_tmp_dir(name)
        try:
            yield tmp
            self._commit(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def _clean_stale_tmp(self) -> None:
        """Remove temporary folders left by processes that died mid-write (caller holds the lock)."""
        for p in self.root.glob(f"{TMP_PREFIX}*"):
            try:
                pid = int(p.name[len(TMP_PREFIX) :].split("-")[-2])
            except (IndexError, ValueError):
                continue
            if _pid_alive(pid):
                continue
            # A replaced folder parked by _commit whose new version never arrived: put it back.
            for parked in p.iterdir() if p.name.startswith(f"{TMP_PREFIX}old-") else ():
                if not (self.root / parked.name).exists():
                    os.replace(parked, self.root / parked.name)
            shutil.rmtree(p, ignore_errors=True)

    def _commit(self, tmp: Path, final: Path) -> None:
        """Move a fully written folder into place (caller holds the lock); replaces `final` if present."""
        for f in tmp.iterdir():  # data on disk before the rename makes it visible
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
        if final.exists():
            trash = self._new_tmp_dir(f"old-{final.name}")
            os.replace(final, trash / final.name)
            os.replace(tmp, final)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, final)

    # ----- base -------------------------------------------------------------------------------
    def has_base(self) -> bool:
        return (self.base_dir / BASE_META).is_file()

    def base_info(self) -> dict[str, Any]:
        if not self.has_base():
            raise SkillLibraryError(
                f"No base checkpoint in the skill library {self.root}: pretrain first (pipeline.train.pretrain)."
            )
        return json.loads((self.base_dir / BASE_META).read_text())

    def base_hash(self) -> str:
        return self.base_info()["base_hash"]

    def save_base(self, policy: ActLoraPolicy, preprocessor, postprocessor, info: dict | None = None) -> str:
        """Store the shared base of `policy` (weights without adapters + processors); returns its hash.

        Refused when the library already holds a different base with skills trained on it: those
        adapters would no longer fit. Saving the same base again is a no-op.
        """
        base_sd = {k: v.detach().cpu().contiguous() for k, v in policy.base_state_dict().items()}
        base_hash = hash_state_dict(base_sd)
        with self._lock():
            self._clean_stale_tmp()
            if self.has_base():
                old = self.base_hash()
                if old == base_hash:
                    return base_hash
                if self.list_skills():
                    raise SkillLibraryError(
                        f"The skill library {self.root} already has base {old[:12]} with skills "
                        f"{self.list_skills()}; refusing to replace it with base {base_hash[:12]}. "
                        "Use a new library folder for a new base."
                    )
            with self._staged(BASE_DIR, self.base_dir) as tmp:
                config = copy.deepcopy(policy.config)
                config.skills = {}
                config._save_pretrained(tmp)
                save_file(base_sd, str(tmp / MODEL_WEIGHTS))
                preprocessor.save_pretrained(tmp)
                postprocessor.save_pretrained(tmp)
                meta = {"base_hash": base_hash, "created": _now(), "policy_type": config.type,
                        "format_version": FORMAT_VERSION, **(info or {})}
                (tmp / BASE_META).write_text(json.dumps(meta, indent=2))
        return base_hash

    def load_base(self, device: str = "cpu") -> tuple[ActLoraPolicy, Any, Any]:
        """The base policy (no adapters) and its pre/post-processors, checked against the stored hash."""
        info = self.base_info()
        register_third_party_plugins()
        config = PreTrainedConfig.from_pretrained(self.base_dir)
        if not isinstance(config, ActLoraConfig):
            raise SkillLibraryError(f"{self.base_dir} holds a {config.type!r} policy, not act_lora.")
        config.device = device
        policy = ActLoraPolicy(config)
        try:
            state = load_file(str(self.base_dir / MODEL_WEIGHTS))
        except (SafetensorError, OSError) as err:
            raise SkillLibraryError(f"Base weights {self.base_dir / MODEL_WEIGHTS} are unreadable: {err}") from None
        policy.load_state_dict(state, strict=True)
        if policy.base_hash() != info["base_hash"]:
            raise SkillLibraryError(
                f"Base weights in {self.base_dir} do not match base.json (hash {policy.base_hash()[:12]} "
                f"!= {info['base_hash'][:12]}): the base checkpoint is corrupt."
            )
        policy.to(device).eval()
        preprocessor, postprocessor = make_pre_post_processors(
            config, pretrained_path=str(self.base_dir),
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        return policy, preprocessor, postprocessor

    # ----- skills ------------------------------------------------------------------------------
    def list_skills(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(
            p.name for p in self.root.iterdir()
            if p.is_dir() and not p.name.startswith((".", "_")) and (p / SKILL_META).is_file()
        )

    def skill_info(self, skill: str) -> SkillInfo:
        path = self.skill_dir(skill) / SKILL_META
        if not path.is_file():
            raise SkillLibraryError(
                f"Skill {skill!r} is not in the library {self.root}; skills: {self.list_skills()}."
            )
        try:
            return SkillInfo(**json.loads(path.read_text()))
        except (json.JSONDecodeError, TypeError) as err:
            raise SkillLibraryError(f"Metadata {path} of skill {skill!r} is corrupt: {err}") from None

    def register_skill(
        self,
        policy: ActLoraPolicy,
        skill: str,
        *,
        dataset: dict[str, Any] | None = None,
        training: dict[str, Any] | None = None,
    ) -> SkillInfo:
        """Write `skill`'s adapter from `policy` into the library (atomic, under the lock).

        The adapter must sit on the library's base (same content hash); re-registering a skill
        replaces its previous adapter in one rename.
        """
        validate_skill_name(skill)
        description = policy.config.skills.get(skill)
        if description is None:
            raise SkillLibraryError(f"The policy has no adapter {skill!r}; it has {policy.skill_names}.")
        adapter_sd = {k: v.cpu() for k, v in policy.adapter_state_dict(skill).items()}
        policy_hash = policy.base_hash()
        with self._lock():
            self._clean_stale_tmp()
            base_hash = self.base_hash()
            if policy_hash != base_hash:
                raise SkillLibraryError(
                    f"Adapter {skill!r} was trained on base {policy_hash[:12]} but the library {self.root} "
                    f"has base {base_hash[:12]}; refusing to register it."
                )
            with self._staged(skill, self.skill_dir(skill)) as tmp:
                save_file(adapter_sd, str(tmp / ADAPTER_WEIGHTS), metadata={"base_hash": base_hash})
                lora = LoraConfig(
                    r=policy.config.lora_r, lora_alpha=policy.config.lora_alpha, lora_dropout=0.0,
                    target_modules=policy.config.lora_target_modules(), bias="none",
                    base_model_name_or_path=f"colada-base-sha256:{base_hash}",
                )
                lora.save_pretrained(str(tmp))
                info = SkillInfo(
                    skill=skill, description=description, base_hash=base_hash, dataset=dataset or {},
                    training=training or {}, created=_now(),
                    adapter={"r": lora.r, "lora_alpha": lora.lora_alpha,
                             "params": sum(t.numel() for t in adapter_sd.values()),
                             "bytes": (tmp / ADAPTER_WEIGHTS).stat().st_size},
                )
                (tmp / SKILL_META).write_text(json.dumps(info.__dict__, indent=2))
        return info

    def record_evaluation(self, skill: str, results: dict[str, Any]) -> SkillInfo:
        """Fill the evaluation slot of a skill's metadata (atomic replace of skill.json)."""
        with self._lock():
            self._clean_stale_tmp()
            info = self.skill_info(skill)
            info.evaluation = {**results, "recorded": _now()}
            path = self.skill_dir(skill) / SKILL_META
            tmp = path.with_name(f"{TMP_PREFIX}{SKILL_META}-{os.getpid()}")
            tmp.write_text(json.dumps(info.__dict__, indent=2))
            os.replace(tmp, path)
        return info

    def attach_skill(self, policy: ActLoraPolicy, skill: str, base_hash: str | None = None) -> SkillInfo:
        """Add `skill`'s adapter from disk onto an already loaded base (refused on a different base).

        `base_hash` may pass the policy's known base hash to skip recomputing it.
        """
        info = self.skill_info(skill)
        policy_hash = base_hash or policy.base_hash()
        if info.base_hash != policy_hash:
            raise SkillLibraryError(
                f"Skill {skill!r} was trained on base {info.base_hash[:12]} but the loaded policy's base is "
                f"{policy_hash[:12]}; an adapter only works on its own base."
            )
        self._check_lora_config(self.skill_dir(skill), policy.config, skill)
        path = self.skill_dir(skill) / ADAPTER_WEIGHTS
        try:
            state = load_file(str(path))
        except (SafetensorError, OSError) as err:
            raise SkillLibraryError(f"Adapter file {path} of skill {skill!r} is corrupt or unreadable: {err}") from None
        policy.add_skill(skill, info.description)
        try:
            policy.load_adapter_state_dict(skill, {k: v.to(next(policy.parameters()).device) for k, v in state.items()})
        except ValueError as err:
            policy.remove_skill(skill)
            raise SkillLibraryError(f"Adapter file {path} of skill {skill!r} does not fit the base: {err}") from None
        return info

    @staticmethod
    def _check_lora_config(folder: Path, config: ActLoraConfig, skill: str) -> None:
        try:
            lora = LoraConfig.from_pretrained(str(folder))
        except Exception as err:  # peft raises ValueError / JSONDecodeError / OSError for bad files
            raise SkillLibraryError(f"Adapter config in {folder} of skill {skill!r} is unreadable: {err}") from None
        if (lora.r, lora.lora_alpha) != (config.lora_r, config.lora_alpha):
            raise SkillLibraryError(
                f"Skill {skill!r} has LoRA r={lora.r}, alpha={lora.lora_alpha}; the base is configured for "
                f"r={config.lora_r}, alpha={config.lora_alpha}."
            )

    def load_policy(self, skills: list[str] | None = None, device: str = "cpu") -> tuple[ActLoraPolicy, Any, Any]:
        """Base + the adapters of `skills` (default: all), ready to route by task or `set_skill`."""
        policy, pre, post = self.load_base(device)
        base_hash = self.base_hash()
        for skill in self.list_skills() if skills is None else skills:
            self.attach_skill(policy, skill, base_hash=base_hash)
        policy.eval()
        return policy, pre, post

    def export_checkpoint(self, skill: str, out_dir: str | Path) -> Path:
        """Write a LeRobot checkpoint (base + one adapter) for `lerobot-eval --policy.path=<out_dir>`."""
        policy, pre, post = self.load_policy([skill])
        out = Path(out_dir)
        policy.save_pretrained(out)
        pre.save_pretrained(out)
        post.save_pretrained(out)
        return out

    # ----- Hub ---------------------------------------------------------------------------------
    def push_skill(self, skill: str, repo_id: str, *, private: bool | None = None, base_repo_id: str | None = None) -> str:
        """Upload one skill's adapter alone (adapter files, skill.json, a model card naming its base)."""
        info = self.skill_info(skill)
        src = self.skill_dir(skill)
        with tempfile.TemporaryDirectory() as tmp:
            for name in (ADAPTER_WEIGHTS, ADAPTER_CONFIG, SKILL_META):
                shutil.copy2(src / name, Path(tmp) / name)
            self._model_card(info, base_repo_id).save(str(Path(tmp) / "README.md"))
            api = HfApi()
            repo = api.create_repo(repo_id=repo_id, private=private, exist_ok=True)
            commit = api.upload_folder(
                repo_id=repo.repo_id, folder_path=tmp, repo_type="model",
                commit_message=f"Add COLADA skill adapter {skill}",
            )
        return str(getattr(commit, "commit_url", repo_id))

    def _model_card(self, info: SkillInfo, base_repo_id: str | None) -> ModelCard:
        data = ModelCardData(
            license="apache-2.0", library_name="peft", pipeline_tag="robotics",
            tags=["robotics", "lerobot", "act_lora", "colada", "lora"], base_model=base_repo_id,
        )
        base = f"[{base_repo_id}](https://huggingface.co/{base_repo_id})" if base_repo_id else "a COLADA ACT-LoRA base"
        text = (
            f"---\n{data.to_yaml()}\n---\n\n# COLADA skill: {info.skill}\n\n"
            f"LoRA adapter (peft) for the skill **{info.description}**, trained on {base}.\n\n"
            f"- Base checkpoint content hash (sha256): `{info.base_hash}`; the adapter only loads on that base.\n"
            f"- LoRA rank {info.adapter.get('r')}, {info.adapter.get('params')} parameters.\n"
            f"- Trained on {info.dataset.get('episodes', '?')} demonstrations.\n\n"
            "Load it with `pipeline.skill_library.SkillLibrary(root).pull_skill(repo_id)` next to the same base.\n"
        )
        return ModelCard(text)

    def pull_skill(self, repo_id: str, skill: str | None = None, *, revision: str | None = None) -> SkillInfo:
        """Download a pushed adapter and register it; refused unless it was trained on this library's base."""
        local = Path(snapshot_download(repo_id=repo_id, revision=revision,
                                       allow_patterns=[ADAPTER_WEIGHTS, ADAPTER_CONFIG, SKILL_META, "README.md"]))
        try:
            remote = SkillInfo(**json.loads((local / SKILL_META).read_text()))
        except (OSError, json.JSONDecodeError, TypeError) as err:
            raise SkillLibraryError(f"{repo_id} is not a COLADA skill (no readable {SKILL_META}): {err}") from None
        name = validate_skill_name(skill or remote.skill)
        with self._lock():
            self._clean_stale_tmp()
            base_hash = self.base_hash()
            if remote.base_hash != base_hash:
                raise SkillLibraryError(
                    f"Skill {remote.skill!r} from {repo_id} was trained on base {remote.base_hash[:12]}, but the "
                    f"library {self.root} has base {base_hash[:12]}; refusing to add it."
                )
            try:
                load_file(str(local / ADAPTER_WEIGHTS))
            except (SafetensorError, OSError) as err:
                raise SkillLibraryError(f"Adapter from {repo_id} is corrupt: {err}") from None
            with self._staged(name, self.skill_dir(name)) as tmp:
                for f in (ADAPTER_WEIGHTS, ADAPTER_CONFIG):
                    shutil.copy2(local / f, tmp / f)
                remote.skill = name
                remote.training = {**remote.training, "pulled_from": repo_id, "pulled": _now()}
                (tmp / SKILL_META).write_text(json.dumps(remote.__dict__, indent=2))
        return remote


def time_skill_switch(policy: ActLoraPolicy, skills: list[str], n: int = 200) -> float:
    """Mean seconds for one hot swap between loaded adapters (`set_skill`)."""
    start = time.perf_counter()
    for i in range(n):
        policy.set_skill(skills[i % len(skills)])
    return (time.perf_counter() - start) / n


__all__ = ["SkillInfo", "SkillLibrary", "SkillLibraryError", "time_skill_switch"]
