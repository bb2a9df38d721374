"""Topic maps: which MCAP topics feed which LeRobot dataset features (YAML, see topic_maps/)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

IMAGE_PREFIX = "observation.images."


@dataclass(frozen=True)
class FeatureSource:
    """One dataset feature read from one topic.

    ``field``: joint-state field (position/velocity/effort) or dotted JSON path; unused for images.
    ``names``: joints to pick by name, in order (joint states) or entry names (JSON vectors).
    ``names_field``: JSON field holding the entry names when ``names`` is not given.
    """

    topic: str
    schemas: tuple[str, ...]
    field: str | None = None
    names: tuple[str, ...] | None = None
    names_field: str | None = None

    @property
    def is_image(self) -> bool:
        return self.field is None


@dataclass(frozen=True)
class TopicMap:
    name: str
    features: dict[str, FeatureSource]
    fps: int | None = None
    robot_type: str | None = None

    @property
    def image_keys(self) -> list[str]:
        return [k for k in self.features if k.startswith(IMAGE_PREFIX)]


def _maps_dir() -> Path:
    return Path(__file__).parent / "topic_maps"  # package data (pyproject: pipeline = ["topic_maps/*.yaml"])


def shipped_maps() -> list[str]:
    """Names of the topic maps shipped in pipeline/topic_maps/."""
    return sorted(p.name[:-5] for p in _maps_dir().iterdir() if p.name.endswith(".yaml"))


def load_topic_map(name_or_path: str | Path) -> TopicMap:
    """Load a shipped map by name (``colada``, ``ros2_arm``) or any YAML file by path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        text, label = path.read_text(), str(path)
    else:
        res = _maps_dir() / f"{name_or_path}.yaml"
        if not res.is_file():
            raise ValueError(f"unknown topic map {name_or_path!r}: shipped maps are {shipped_maps()}, or give a YAML path")
        text, label = res.read_text(), f"topic map {name_or_path}"
    raw = yaml.safe_load(text) or {}
    if not isinstance(raw.get("features"), dict) or not raw["features"]:
        raise ValueError(f"{label}: needs a non-empty 'features' mapping")
    features = {}
    for key, spec in raw["features"].items():
        if not isinstance(spec, dict) or "topic" not in spec or "schema" not in spec:
            raise ValueError(f"{label}: feature {key!r} needs 'topic' and 'schema'")
        if "/" in key:
            raise ValueError(f"{label}: feature name {key!r} must not contain '/'")
        schemas = spec["schema"] if isinstance(spec["schema"], list) else [spec["schema"]]
        is_image = key.startswith(IMAGE_PREFIX)
        if not is_image and not spec.get("field"):
            raise ValueError(f"{label}: vector feature {key!r} needs a 'field'")
        features[key] = FeatureSource(
            topic=spec["topic"],
            schemas=tuple(schemas),
            field=None if is_image else spec["field"],
            names=tuple(spec["names"]) if spec.get("names") else None,
            names_field=spec.get("names_field"),
        )
    if "observation.state" not in features or "action" not in features:
        raise ValueError(f"{label}: a topic map must feed at least 'observation.state' and 'action'")
    return TopicMap(name=raw.get("name", Path(label).stem), features=features, fps=raw.get("fps"),
                    robot_type=raw.get("robot_type"))
