"""The four views as single calls (what `colada viz ...` and the tests run): build the recording,
write the .rrd, print how to open it, optionally spawn or serve a viewer."""

from __future__ import annotations

from pathlib import Path

from viz import rerun_compat as rc
from viz.episode import LogOptions, episode_blueprint, load_dataset_episode, load_mcap_episode, log_episode
from viz.output import ViewerConfig, finish

APP_ID = "colada"  # one app id per view below: the viewer keeps a stored blueprint per app id


def view_dataset(skill: str, episode: int = 0, datasets_dir: str | Path = "datasets",
                 viewer: ViewerConfig = ViewerConfig(), options: LogOptions = LogOptions()) -> Path:
    """Episode `episode` of datasets/<skill>/ -> outputs/viz/<skill>_episode<i>.rrd (or viewer.save)."""
    ep = load_dataset_episode(skill, episode, datasets_dir)
    rec = rc.new_recording(f"{APP_ID}_episode")
    log_episode(rec, "episode", ep, options)
    return finish(rec, episode_blueprint("episode", list(ep.images)), f"{skill}_episode{episode}", viewer)


def view_mcap(path: str | Path, viewer: ViewerConfig = ViewerConfig(), options: LogOptions = LogOptions()) -> Path:
    """A raw MCAP recording -> outputs/viz/<file stem>.rrd (or viewer.save)."""
    ep = load_mcap_episode(path)
    rec = rc.new_recording(f"{APP_ID}_episode")
    log_episode(rec, "episode", ep, options)
    skill = ep.metadata.get("skill", "mcap")
    return finish(rec, episode_blueprint("episode", list(ep.images)), f"{skill}_{Path(path).stem}", viewer)


def view_rollout(cfg, viewer: ViewerConfig = ViewerConfig(), controller=None) -> Path:
    """A learned skill's rollout beside the scripted demonstration (`cfg`: viz.rollout.RolloutViewConfig)."""
    from viz.rollout import log_rollout_view, rollout_blueprint

    rec = rc.new_recording(f"{APP_ID}_rollout")
    runs = log_rollout_view(rec, cfg, controller)
    return finish(rec, rollout_blueprint([r.root for r in runs]), f"{cfg.skill}_rollout", viewer)


def view_session(log: str | Path, extras=None, viewer: ViewerConfig = ViewerConfig()) -> Path:
    """A dialogue session log (JSONL) -> outputs/viz/session_<log stem>.rrd (`extras`: viz.session.SessionExtras)."""
    from viz.session import SessionExtras, log_session, read_session, session_blueprint

    events = read_session(log)
    extras = extras or SessionExtras()
    rec = rc.new_recording(f"{APP_ID}_session")
    counts = log_session(rec, events, extras)
    roots = [f"session/rollouts/step{e.get('step')}_{e.get('skill')}" for e in events
             if e["event"] == "stage_end" and e.get("stage") == "execute"
             and (e.get("recording") or e.get("skill") in extras.rollouts)]
    print("viz session: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
    return finish(rec, session_blueprint(roots), f"session_{Path(log).stem}", viewer)
