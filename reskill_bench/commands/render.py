"""``reskill-bench render``: a video of a run's final policy (or of a task's demonstrators) on evaluation seeds."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reskill_bench.errors import UserError

EPILOG = """\
examples:
  reskill-bench render results/ladder/ladder-control/runs/fetch-push-control/reskill-no-residual/seed-0
  reskill-bench render runs/fetch-slippery-push/ppo/seed-0 --episodes 5 --out ppo.gif
  reskill-bench render --method scripted --task fetch-push-control --out push-demo.mp4

The episodes are the run's evaluation episodes: reset seeds 1000000, 1000001, ..., deterministic actions,
success = is_success at the last step, exactly as the runner evaluates. The policy is the run's final
checkpoint, which the runner keeps in the cache (named by the run's config hash and directory), so a run
trained on another machine renders only after it is run again here. Each frame shows the episode, the step
and a success flag (top right: green while is_success holds, red otherwise); each episode's last frame is
held a moment. .gif is written with pillow, .mp4 with imageio's ffmpeg (H.264).

Rendering is offscreen OpenGL: on a headless Linux machine install OSMesa (Debian/Ubuntu:
apt-get install libosmesa6) and it is found by itself (or set MUJOCO_GL=osmesa); MUJOCO_GL=egl uses a GPU
driver's EGL. Without any backend the command stops with one line saying so.
"""


def _int_in(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value
    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("render", help="video of a run's final policy (or of the demonstrators)",
                              description="Render a run's final policy on its evaluation seeds to a GIF or MP4.",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", nargs="?", help="run directory (holds config.json)")
    p.add_argument("--method", help="an evaluation-only method to render instead of a run (scripted)")
    p.add_argument("--task", help="the task --method runs on")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="--method setting (repeatable), "
                   "e.g. controller=pick-and-place")
    p.add_argument("--episodes", type=_int_in(1, 1000), default=3, help="evaluation episodes to render (default 3)")
    p.add_argument("--out", help="output file, .mp4 or .gif (default <task>_<method>_seed-<k>.mp4 here)")
    p.add_argument("--size", type=_int_in(16, 2048), default=480, help="frame width and height in pixels (default 480)")
    p.add_argument("--fps", type=_int_in(1, 240), default=None, help="frames per second (default: the task's "
                   "control rate, i.e. real time)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reskill_bench import policies, render

    if args.run_dir and (args.method or args.task or args.set):
        raise UserError("give either RUN_DIR or --method/--task, not both")
    if not args.run_dir and not (args.method and args.task):
        raise UserError("give a RUN_DIR, or --method and --task (e.g. --method scripted --task fetch-push-control)")
    if args.out:
        render.check_video_path(args.out)
    if args.run_dir and not Path(args.run_dir).expanduser().is_dir():
        raise UserError(f"RUN_DIR {args.run_dir!r} is not a directory")
    backend = render.ensure_gl()  # first: a machine that cannot render learns it before any model loads

    if args.run_dir:
        policy = policies.policy_from_run(args.run_dir)
    else:
        from reskill_bench.settings import parse_settings

        policy = policies.policy_for_method(args.method, args.task, parse_settings(args.set))
    if policy.note:
        print(f"reskill-bench render: note: {policy.note}", file=sys.stderr)
    out = Path(args.out).expanduser() if args.out else Path(
        f"{policy.task.name}_{policy.method.replace(':', '_')}_seed-{policy.seed}.mp4")
    render.check_video_path(out)

    from tqdm import tqdm

    env = render.make_render_env(policy.task, args.size, args.size)
    try:
        fps = args.fps or float(env.metadata.get("render_fps") or 25)
        bar = tqdm(total=args.episodes * policy.task.horizon, unit="frame", desc=f"render {policy.label}",
                   disable=args.no_progress or not sys.stderr.isatty(), dynamic_ncols=True)
        clips = render.play(policy.agent, env, args.episodes, width=args.size, height=args.size,
                            progress=bar.update)
        bar.close()
    finally:
        render.close_render_env(env)
    frames = render.write_video(out, clips, fps)
    wins = sum(c.success for c in clips)
    steps = f" at {policy.env_steps} env steps" if policy.env_steps else ""
    print(f"{out}: {len(clips)} evaluation episode(s) of {policy.label}{steps}, success {wins}/{len(clips)}, "
          f"{frames} frames at {fps:g} fps ({backend})")
    return 0
