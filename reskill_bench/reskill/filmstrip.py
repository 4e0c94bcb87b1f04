"""Skill filmstrips: what skills drawn from the flow prior do from a state, beside skills drawn from N(0, I).

From each of a few start states of a task (reset seeds ``seed, seed+1, ...``), K skills are drawn from the
state-conditioned flow prior and K from N(0, I), and each is decoded closed loop in the simulator for
``skills`` consecutive skills (z re-drawn at every skill boundary, from the current skill state for the
prior, as :func:`reskill_bench.reskill.meaningful.run_skill_analysis` does). The end-effector path and the
task object's path of every execution are drawn top-down (x-y) in a matplotlib figure with two panels per
start state: prior left, N(0, I) right. This is the picture behind the meaningful-skill ratio: prior draws
go to the block and move it, isotropic draws wander.

The end effector is the first three numbers of ``obs["observation"]`` (the gripper position in every suite
of this harness); the object is ``env.unwrapped.object_position(object_name)``.

Optionally the executions from the first start state are rendered into a short GIF, prior and N(0, I)
side by side (needs a GL backend: :func:`reskill_bench.render.ensure_gl`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from reskill_bench.reskill.meaningful import DEFAULT_THRESHOLD, displacement

SOURCES = ("prior", "isotropic")
TITLES = {"prior": "flow prior p(z | s)", "isotropic": "N(0, I)"}


@dataclass
class Path3:
    """One execution: end-effector and object positions at its start and after every step, ``(T+1, 3)``."""

    ee: np.ndarray
    obj: np.ndarray
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def moved(self) -> float:
        """The object's largest distance from where it started (the meaningful-skill measure)."""
        return float(displacement(self.obj))


@dataclass
class StartPaths:
    """The executions from one start state, by source."""

    seed: int
    goal: np.ndarray
    paths: dict[str, list[Path3]] = field(default_factory=dict)


def _skill_state(env, obs) -> torch.Tensor:
    return torch.as_tensor(np.asarray(env.unwrapped.skill_state(obs), dtype=np.float32)).unsqueeze(0)


@torch.no_grad()
def _execute(model, env, seed: int, source: str, skills: int, gen: torch.Generator, object_name: str,
             render: bool) -> Path3:
    """Reset to the start state of ``seed`` and run ``skills`` skills drawn from ``source``, closed loop."""
    obs, _ = env.reset(seed=seed)
    u = env.unwrapped
    ee, obj = [np.asarray(obs["observation"][:3], float)], [u.object_position(object_name)]
    frames = [env.render()] if render else []
    for _ in range(skills):
        if source == "prior":
            z = model.sample_prior(_skill_state(env, obs), generator=gen)
        else:
            z = torch.randn(1, model.z_dim, generator=gen)
        for _ in range(model.horizon):
            a = model.decode(z, _skill_state(env, obs))[0].numpy()
            obs, _, terminated, truncated, _ = env.step(a)
            ee.append(np.asarray(obs["observation"][:3], float))
            obj.append(u.object_position(object_name))
            if render:
                frames.append(env.render())
            if terminated or truncated:
                return Path3(np.asarray(ee), np.asarray(obj), frames)
    return Path3(np.asarray(ee), np.asarray(obj), frames)


def collect_paths(model, env, *, starts: int = 3, k: int = 5, seed: int = 0, skills: int = 2,
                  object_name: str = "object0", render_first: bool = False) -> list[StartPaths]:
    """K executions per source from each of ``starts`` start states (``render_first``: with frames, for
    the first start state; ``env`` must then render ``rgb_array``)."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for i in range(starts):
        obs, _ = env.reset(seed=seed + i)
        start = StartPaths(seed + i, np.asarray(obs["desired_goal"], float).reshape(-1, 3))
        for source in SOURCES:
            start.paths[source] = [_execute(model, env, seed + i, source, skills, gen, object_name,
                                            render_first and i == 0) for _ in range(k)]
        out.append(start)
    return out


def draw(starts: list[StartPaths], path: str | os.PathLike, *, title: str = "",
         threshold: float = DEFAULT_THRESHOLD, dpi: int = 90) -> Path:
    """The top-down figure: one row per start state, the prior's executions left and N(0, I)'s right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(starts)
    fig, axes = plt.subplots(rows, 2, figsize=(7.2, 3.3 * rows + 0.5), squeeze=False)
    colours = plt.get_cmap("tab10").colors
    for r, start in enumerate(starts):
        every = np.concatenate([np.concatenate([p.ee, p.obj]) for ps in start.paths.values() for p in ps]
                               + [start.goal])[:, :2]
        lo, hi = every.min(0), every.max(0)
        centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2 + 0.04, 0.1)
        for c, source in enumerate(SOURCES):
            ax = axes[r][c]
            paths = start.paths[source]
            for j, p in enumerate(paths):
                col = colours[j % len(colours)]
                ax.plot(p.ee[:, 0], p.ee[:, 1], "-", color=col, lw=1.2, alpha=0.9)
                ax.plot(p.ee[-1, 0], p.ee[-1, 1], "o", color=col, ms=3)
                if p.moved > threshold:  # only the objects that moved: a still one is the start marker
                    ax.plot(p.obj[:, 0], p.obj[:, 1], "--", color=col, lw=2.2)
                    ax.plot(p.obj[-1, 0], p.obj[-1, 1], "s", color=col, ms=5, mfc="none")
            first = paths[0]
            ax.plot(*first.ee[0, :2], "o", color="black", ms=7, mfc="white", label="gripper start")
            ax.plot(*first.obj[0, :2], "s", color="black", ms=8, label="object start")
            ax.plot(start.goal[:, 0], start.goal[:, 1], "*", color="red", ms=11, label="goal")
            moved = sum(p.moved > threshold for p in paths)
            ax.set_title(f"{TITLES[source]}: {moved}/{len(paths)} move the object > {threshold * 100:g} cm",
                         fontsize=9)
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"start seed {start.seed}\ny (m)", fontsize=8)
            if r == rows - 1:
                ax.set_xlabel("x (m)", fontsize=8)
    axes[0][1].legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.suptitle(title + "\nlines: gripper paths; dashed: object paths (when it moved)", fontsize=9)
    fig.tight_layout()
    out = Path(path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    try:
        fig.savefig(tmp, dpi=dpi, format=out.suffix.lstrip(".") or "png")
        os.replace(tmp, out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out


def _video(start: StartPaths, path: str | os.PathLike, fps: float) -> int:
    """The first start state's executions as a GIF/MP4: prior | N(0, I) side by side, skill by skill."""
    from reskill_bench.render import EpisodeClip, annotate, write_video

    clips = []
    for j, (p, q) in enumerate(zip(start.paths["prior"], start.paths["isotropic"])):
        n = max(len(p.frames), len(q.frames))
        clip = EpisodeClip(seed=start.seed)
        for t in range(n):
            panels = []
            for source, x in (("prior", p), ("isotropic", q)):
                frame = x.frames[min(t, len(x.frames) - 1)]
                moved = displacement(x.obj[:min(t, len(x.obj) - 1) + 1]) > DEFAULT_THRESHOLD
                panels.append(annotate(frame, f"{'prior' if source == 'prior' else 'N(0,I)'} z{j + 1} t{t}",
                                       bool(moved)))
            clip.frames.append(np.concatenate(panels, axis=1))
        clips.append(clip)
    return write_video(path, clips, fps)


def write_filmstrip(model, task: str, path: str | os.PathLike, *, starts: int = 3, k: int = 5, seed: int = 0,
                    skills: int = 3, threshold: float = DEFAULT_THRESHOLD, object_name: str = "object0",
                    video: str | os.PathLike | None = None, video_size: int = 160,
                    model_name: str = "") -> dict[str, Any]:
    """Collect the paths on ``task`` and draw them to ``path`` (PNG); with ``video``, also the first start
    state's executions as a GIF or MP4 (the object-moved flag lit once it moved > 1 cm). Returns what was
    drawn: the counts of executions that moved the object, by source."""
    from reskill_bench.tasks import get_task

    spec = get_task(task)
    if video is not None:
        from reskill_bench.render import check_video_path, close_render_env, ensure_gl, make_render_env

        check_video_path(video)
        ensure_gl()
        env = make_render_env(spec, video_size, video_size)
    else:
        env = spec.make()
    try:
        found = collect_paths(model, env, starts=starts, k=k, seed=seed, skills=skills, object_name=object_name,
                              render_first=video is not None)
    finally:
        if video is not None:
            close_render_env(env)
        else:
            env.close()
    config = getattr(getattr(model, "config", None), "name", "") or "?"
    title = (f"{task}: {k} skill draws per source from {starts} start states, "
             f"{skills} x {model.horizon} steps each\n{model_name + ', ' if model_name else ''}config {config}")
    out = draw(found, path, title=title, threshold=threshold)
    result: dict[str, Any] = {"filmstrip": str(out), "starts": starts, "k": k, "skills": skills,
                              "moved": {s: int(sum(p.moved > threshold for st in found for p in st.paths[s]))
                                        for s in SOURCES},
                              "executions": starts * k}
    if video is not None:
        fps = float(env.metadata.get("render_fps") or 25)
        result["video"] = str(video)
        result["video_frames"] = _video(found[0], video, fps)
    return result


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def check_paths(path: str | os.PathLike | None, video: str | os.PathLike | None = None) -> None:
    """Refuse a figure or video file name this module cannot write, before any work starts; with a video,
    also make sure a GL backend renders (a one-line UserError otherwise). Nothing asked, nothing checked."""
    from reskill_bench.errors import UserError

    if path is None:
        if video is not None:
            raise UserError("--filmstrip-video needs --filmstrip FILE (the figure it accompanies)")
        return
    p = Path(path).expanduser()
    if p.suffix.lower() not in FIGURE_SUFFIXES:
        raise UserError(f"--filmstrip {str(path)!r}: the file name must end in {', '.join(FIGURE_SUFFIXES)}")
    if p.is_dir():
        raise UserError(f"--filmstrip {str(path)!r} is a directory")
    if video is not None:
        from reskill_bench.render import check_video_path, ensure_gl

        check_video_path(video)
        ensure_gl()


def summary_line(r: dict[str, Any]) -> str:
    """One line for a human: where the filmstrip went and how many executions moved the object."""
    video = f", video {r['video']} ({r['video_frames']} frames)" if r.get("video") else ""
    return (f"  filmstrip {r['filmstrip']}: object moved by {r['moved']['prior']}/{r['executions']} prior and "
            f"{r['moved']['isotropic']}/{r['executions']} N(0, I) executions{video}")


def for_skills_eval(args) -> dict[str, Any] | None:
    """``skills-eval --filmstrip FILE [--filmstrip-video FILE]``: the filmstrip of the evaluated model on
    its ``--task`` from start seeds ``--seed, --seed+1, ...``, with its ``--threshold`` and ``--object``."""
    if not getattr(args, "filmstrip", None):
        return None
    from reskill_bench.reskill.model import load_skill_model

    model_path = Path(args.model).expanduser()
    model_path = model_path / "model.pt" if model_path.is_dir() else model_path
    model = load_skill_model(model_path)
    # an artifact's model.pt is named by its directory (the store key)
    name = f"skill model {model_path.parent.name}" if model_path.name == "model.pt" else model_path.name
    return write_filmstrip(model, args.task, args.filmstrip, seed=args.seed, threshold=args.threshold,
                           object_name=args.object, video=args.filmstrip_video, model_name=name)
