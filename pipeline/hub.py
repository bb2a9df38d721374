"""Share per-skill datasets on the Hugging Face Hub: ``push SKILL REPO`` and ``pull REPO [SKILL]``.

Push loads datasets/<skill> with LeRobotDataset (it must be a finalized v3.0 dataset: convert always
finalizes), refreshes its card and uploads with LeRobot's ``push_to_hub`` (card with our summary, v3.0
tag). Pull downloads a dataset repo into a temp folder beside datasets/<skill>, checks that it loads and
renames it into place.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from huggingface_hub import snapshot_download

from recorders.session import check_skill
from pipeline.dataset_card import card_summary, write_card
from pipeline.video_backend import video_backend


def _check_repo_id(repo_id: str) -> str:
    parts = repo_id.split("/") if isinstance(repo_id, str) else []
    if len(parts) != 2 or not all(parts) or any(p in (".", "..") for p in parts):
        raise ValueError(f"invalid Hub repo id {repo_id!r}: expected 'owner/name'")
    return repo_id


def push(
    skill: str,
    repo_id: str,
    datasets_dir: str | Path = "datasets",
    *,
    private: bool | None = None,
    branch: str | None = None,
    license: str = "apache-2.0",
    push_videos: bool = True,
) -> str:
    """Upload datasets/<skill> to the dataset repo ``repo_id``; returns the repo URL."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    check_skill(skill)
    _check_repo_id(repo_id)
    root = Path(datasets_dir) / skill
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{root}: no LeRobot dataset here (run `colada convert {skill}` first)")
    ds = LeRobotDataset(repo_id, root=root, video_backend=video_backend())  # reads the finalized dataset; fails on a half-written one
    write_card(root, skill)
    ds.push_to_hub(branch=branch, tags=["colada", skill], license=license, private=private, push_videos=push_videos,
                   dataset_description=card_summary(root, skill))
    url = f"https://huggingface.co/datasets/{repo_id}"
    print(f"pushed {skill} ({ds.meta.total_episodes} episodes, {ds.meta.total_frames} frames) to {url}")
    return url


def pull(
    repo_id: str,
    skill: str | None = None,
    datasets_dir: str | Path = "datasets",
    *,
    revision: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Download dataset repo ``repo_id`` into datasets/<skill> (skill defaults to the repo's name)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    _check_repo_id(repo_id)
    skill = check_skill(skill or repo_id.split("/")[1])
    datasets_dir = Path(datasets_dir)
    target = datasets_dir / skill
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target} exists: pass overwrite=True (--overwrite) or another SKILL name")
    datasets_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{skill}.pull-", dir=datasets_dir))
    try:
        work = tmp / skill
        snapshot_download(repo_id, repo_type="dataset", revision=revision, local_dir=work)
        shutil.rmtree(work / ".cache", ignore_errors=True)  # huggingface_hub's download bookkeeping
        ds = LeRobotDataset(repo_id, root=work, video_backend=video_backend())  # a repo that is not a LeRobot dataset fails here
        if target.exists():
            target.rename(tmp / f"{skill}.old")
        work.rename(target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"pulled {repo_id} into {target} ({ds.meta.total_episodes} episodes, {ds.meta.total_frames} frames)")
    return target
