"""push/pull of per-skill datasets. There is no network here: the Hub itself is faked at the
huggingface_hub boundary (HfApi.create_repo/upload_folder/create_tag/delete_tag, DatasetCard.push_to_hub,
snapshot_download) by a folder that stores what would be uploaded; everything up to those calls is real."""

from __future__ import annotations

import fnmatch
import shutil
from pathlib import Path

import huggingface_hub
import pytest
from mcap_helpers import write_episode

import pipeline.hub as hub
from pipeline.convert import ConvertConfig, convert


class FakeHub:
    def __init__(self, root: Path):
        self.root, self.calls = root, []

    def install(self, monkeypatch):
        fake = self

        def create_repo(self, repo_id, private=None, repo_type=None, exist_ok=False, **kw):
            fake.calls.append(("create_repo", repo_id, repo_type, private))
            (fake.root / repo_id).mkdir(parents=True, exist_ok=True)

        def upload_folder(self, repo_id, folder_path, repo_type=None, revision=None, allow_patterns=None,
                          ignore_patterns=None, **kw):
            fake.calls.append(("upload_folder", repo_id, repo_type, tuple(ignore_patterns or ())))
            src = Path(folder_path)
            for f in src.rglob("*"):
                rel = f.relative_to(src).as_posix()
                if f.is_file() and not any(fnmatch.fnmatch(rel, p + "*") for p in ignore_patterns or ()):
                    (fake.root / repo_id / rel).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(f, fake.root / repo_id / rel)

        def create_tag(self, repo_id, tag, revision=None, repo_type=None, **kw):
            fake.calls.append(("create_tag", repo_id, tag))

        def delete_tag(self, repo_id, tag, repo_type=None, **kw):
            fake.calls.append(("delete_tag", repo_id, tag))

        def card_push(card, repo_id, repo_type=None, revision=None, **kw):
            fake.calls.append(("card", repo_id, repo_type))
            (fake.root / repo_id / "README.md").write_text(str(card))

        def snapshot_download(repo_id, repo_type=None, revision=None, local_dir=None, **kw):
            fake.calls.append(("snapshot_download", repo_id, repo_type))
            if not (fake.root / repo_id).exists():
                raise huggingface_hub.errors.LocalEntryNotFoundError(f"no repo {repo_id}")
            shutil.copytree(fake.root / repo_id, local_dir, dirs_exist_ok=True)
            return str(local_dir)

        for name, fn in (("create_repo", create_repo), ("upload_folder", upload_folder),
                         ("create_tag", create_tag), ("delete_tag", delete_tag)):
            monkeypatch.setattr(huggingface_hub.HfApi, name, fn)
        monkeypatch.setattr(huggingface_hub.DatasetCard, "push_to_hub", card_push)
        monkeypatch.setattr(hub, "snapshot_download", snapshot_download)
        return self


@pytest.fixture
def dataset(tmp_path):
    for i in range(2):
        write_episode(tmp_path / "rec" / f"episode_{i:06d}.mcap", steps=8, seed=i, success=i == 0)
    convert("place_bread", tmp_path / "rec", ConvertConfig(datasets_dir=tmp_path / "datasets", video=False))
    return tmp_path / "datasets"


def test_push_then_pull_round_trip(tmp_path, dataset, monkeypatch):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    fake = FakeHub(tmp_path / "hub").install(monkeypatch)
    url = hub.push("place_bread", "someone/colada-place_bread", dataset)
    assert url.endswith("datasets/someone/colada-place_bread")
    kinds = [c[0] for c in fake.calls]
    assert kinds[:2] == ["create_repo", "upload_folder"] and "card" in kinds and ("create_tag", "someone/colada-place_bread", "v3.0") in fake.calls
    assert all(c[2] == "dataset" for c in fake.calls if c[0] in ("create_repo", "upload_folder", "card"))
    card = (tmp_path / "hub/someone/colada-place_bread/README.md").read_text()
    assert "colada" in card and "**Demonstrations:** 2 episodes" in card and "50% (1/2" in card

    pulled = hub.pull("someone/colada-place_bread", "bread_copy", tmp_path / "other")
    assert pulled == tmp_path / "other" / "bread_copy"
    ds = LeRobotDataset("someone/colada-place_bread", root=pulled)
    orig = LeRobotDataset("colada/place_bread", root=dataset / "place_bread")
    assert ds.meta.total_episodes == 2 and len(ds) == len(orig)
    assert (ds[5]["action"] == orig[5]["action"]).all()
    assert [p.name for p in (tmp_path / "other").iterdir()] == ["bread_copy"]  # no temp folder left


def test_pull_refuses_to_clobber_and_cleans_up_on_failure(tmp_path, dataset, monkeypatch):
    FakeHub(tmp_path / "hub").install(monkeypatch)
    with pytest.raises(FileExistsError, match="place_bread exists"):
        hub.pull("someone/place_bread", datasets_dir=dataset)
    with pytest.raises(huggingface_hub.errors.LocalEntryNotFoundError):
        hub.pull("someone/missing", datasets_dir=dataset)
    (tmp_path / "hub/someone/not_lerobot").mkdir(parents=True)
    (tmp_path / "hub/someone/not_lerobot/README.md").write_text("hello")
    with pytest.raises(Exception):
        hub.pull("someone/not_lerobot", datasets_dir=dataset)
    assert sorted(p.name for p in dataset.iterdir()) == ["place_bread"]


@pytest.mark.parametrize("repo", ["noslash", "a/b/c", "../x", ""])
def test_bad_names_are_refused_before_any_hub_call(tmp_path, dataset, monkeypatch, repo):
    fake = FakeHub(tmp_path / "hub").install(monkeypatch)
    with pytest.raises(ValueError, match="invalid Hub repo id"):
        hub.push("place_bread", repo, dataset)
    with pytest.raises(ValueError, match="invalid skill name"):
        hub.push("../place_bread", "someone/x", dataset)
    with pytest.raises(FileNotFoundError, match="colada convert"):
        hub.push("no_such_skill", "someone/x", dataset)
    assert fake.calls == []
