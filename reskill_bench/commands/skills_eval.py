"""``reskill-bench skills-eval``: a skill model's fidelity to its demonstrators (closed-loop oracle success)
and its meaningful-skill ratio, prior against N(0, I)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from reskill_bench.checks import check_output_file, float_range, int_range, seed_type
from reskill_bench.errors import UserError
from reskill_bench.io import atomic_write_json

EPILOG = """\
examples:
  reskill-bench skills-eval ~/.cache/reskill-bench/skill-model/<key>/model.pt --task fetch-slippery-push
  reskill-bench skills-eval model.pt --task fetch-table-cleanup --samples 500 --threshold 0.02 --json
  reskill-bench skills-eval model.pt --task fetch-slippery-push --skills-per-episode 1 --out eval.json

A skill execution is meaningful when the task object moves more than --threshold metres (default 0.01)
during its H steps. From each start state of the task (reset with seeds --seed, --seed+1, ...) skills are
chained for a whole episode (or --skills-per-episode of them), z drawn afresh at every skill start from
the model's state-conditioned flow prior and, separately, from N(0, I), each executed with the decoder in
closed loop on the task's skill state. Fractions come with seeded bootstrap 95 % CIs (episodes resampled).
Reset states alone (--skills-per-episode 1) are a harsh test: in the demonstrations too, the first skill
of an episode mostly approaches the object without moving it.

Fidelity (--fidelity-episodes, default 100; 0 skips it): the task's own demonstrators, noise-free, act as an
oracle high level. At every skill boundary the simulator state is copied, the demonstrator's next H actions
are rolled out from the copy, encoded and decoded, and the decoded skill runs closed loop. Reported: the
oracle's success at the last step (the harness's rule) and at any step, the demonstrator's own success on the
same seeds, their ratio with bootstrap CIs, and the action error along the oracle rollouts.
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "skills-eval", help="meaningful-skill ratio: state-conditioned prior vs N(0, I)",
        description="Meaningful-skill analysis of a trained skill model on a (downstream) task.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", metavar="MODEL", help="skill-model checkpoint (model.pt, or its artifact directory)")
    p.add_argument("--task", required=True, help="task whose start states are sampled (e.g. fetch-slippery-push)")
    p.add_argument("--samples", type=int_range(1, 10**6), default=200,
                   help="start states (episodes) per source (default 200)")
    p.add_argument("--skills-per-episode", type=int_range(1, 10**4), default=None,
                   help="skills chained from each start state (default: a whole episode, task horizon / H; "
                        "1 tests reset states only)")
    p.add_argument("--threshold", type=float_range(0.0, 10.0, lo_open=True), default=0.01,
                   help="object displacement in metres (default 0.01)")
    p.add_argument("--seed", type=seed_type, default=0, help="first reset seed; also seeds z draws and bootstrap")
    p.add_argument("--object", default="object0", help="the task object whose motion is tested")
    p.add_argument("--fidelity-episodes", type=int_range(0, 10**5), default=100, metavar="N",
                   help="oracle episodes per demonstrator for the fidelity figures (default 100; 0 skips them)")
    p.add_argument("--dataset", help="dataset for the held-out reconstruction MSE (default: the model's own)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--out", help="also write the JSON result to this file")
    p.add_argument("--filmstrip", metavar="FILE", help="also draw the end-effector and object paths of prior and "
                   "N(0, I) skills from 3 start states, top-down (.png/.svg/.pdf; reskill_bench.reskill.filmstrip)")
    p.add_argument("--filmstrip-video", metavar="FILE", help="with --filmstrip: the first start state's skills "
                   "rendered side by side (.gif/.mp4; needs a GL backend, see `reskill-bench render --help`)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _model_path(text: str) -> Path:
    path = Path(text).expanduser()
    return path / "model.pt" if path.is_dir() else path


def _heldout_mse(model, dataset: str | None) -> dict[str, Any] | None:
    """Reconstruction MSE on the validation windows of the model's dataset (or of ``dataset``)."""
    from reskill_bench.reskill.train import evaluate

    meta = getattr(model, "meta", {}) or {}
    path = dataset or meta.get("dataset_path")
    if not path:
        return None
    if not Path(path).expanduser().exists():
        if dataset:
            raise UserError(f"--dataset {dataset!r} does not exist")
        return {"dataset": path, "error": "the model's dataset is no longer there (pass --dataset)"}
    from reskill_bench.data import load_dataset, windows_from_dataset

    ds = load_dataset(Path(path).expanduser())
    _, val = windows_from_dataset(ds, horizon=model.horizon, val_fraction=model.config.val_fraction,
                                  seed=model.config.seed)
    if val.state_dim != model.state_dim or val.action_dim != model.action_dim:
        raise UserError(f"dataset {path!r} has state/action dims {val.state_dim}/{val.action_dim}, "
                        f"the model {model.state_dim}/{model.action_dim}")
    figures = evaluate(model, val)
    return {"dataset": str(path), "windows": len(val), "recon_mse": figures["recon"],
            "actions_at_bounds": figures["at_bounds"]}


def evaluate_skills(model_path: str, task: str, *, samples: int = 200, skills_per_episode: int | None = None,
                    threshold: float = 0.01, seed: int = 0, object_name: str = "object0",
                    dataset: str | None = None, progress: bool = True,
                    fidelity_episodes: int = 100) -> dict[str, Any]:
    """The whole analysis as a JSON-ready dict (what the verb prints)."""
    from tqdm.auto import tqdm

    from reskill_bench.reskill.meaningful import run_skill_analysis
    from reskill_bench.reskill.model import load_skill_model
    from reskill_bench.tasks import get_task

    if samples < 1:
        raise UserError("--samples must be >= 1")
    if skills_per_episode is not None and skills_per_episode < 1:
        raise UserError("--skills-per-episode must be >= 1")
    if threshold <= 0:
        raise UserError("--threshold must be > 0")
    if fidelity_episodes < 0:
        raise UserError("--fidelity-episodes must be >= 0")
    spec = get_task(task)
    model = load_skill_model(_model_path(model_path))
    if spec.skill_state_dim != model.state_dim or spec.action_dim != model.action_dim:
        raise UserError(f"task {task!r} has skill state {spec.skill_state_dim} / action {spec.action_dim}, "
                        f"the model expects {model.state_dim} / {model.action_dim}")
    if skills_per_episode is None:  # what a fresh high-level policy executes in one episode
        skills_per_episode = max(1, spec.horizon // model.horizon)
    env = spec.make()
    try:
        _check_object(env, object_name, seed)
        bar = tqdm(total=samples, desc=f"skills-eval {task}", disable=not progress, dynamic_ncols=True)
        rollouts = run_skill_analysis(model, env, samples=samples, seed=seed, skills_per_episode=skills_per_episode,
                                      object_name=object_name, progress=bar)
        bar.close()
    finally:
        env.close()
    result: dict[str, Any] = {
        "model": str(_model_path(model_path)), "task": task, "samples": samples,
        "skills_per_episode": skills_per_episode, "threshold_m": threshold, "seed": seed,
        "horizon": model.horizon, "config": model.config.name,
    }
    for name, r in rollouts.items():
        result[name] = r.summary(threshold, seed=seed)
    result["heldout"] = _heldout_mse(model, dataset)
    if fidelity_episodes and spec.demonstrators:
        from reskill_bench.reskill.fidelity import measure_fidelity

        bar = tqdm(total=fidelity_episodes * len(spec.demonstrators), desc=f"fidelity {task}", disable=not progress,
                   dynamic_ncols=True)
        result["fidelity"] = measure_fidelity(model, task, episodes=fidelity_episodes, seed=seed, progress=bar)
        bar.close()
    return result


def _check_object(env, name: str, seed: int) -> None:
    """``--object`` names an object of the task (a UserError listing the way to name one otherwise)."""
    env.reset(seed=seed)
    try:
        env.unwrapped.object_position(name)
    except (KeyError, ValueError, IndexError, AttributeError) as exc:
        raise UserError(f"--object {name!r} is not an object of this task (object0 is its manipulated object; "
                        f"{type(exc).__name__})") from None


def _print_human(r: dict[str, Any]) -> None:
    print(f"skills-eval {r['task']}: {r['samples']} start states x {r['skills_per_episode']} skill(s), "
          f"H={r['horizon']}, meaningful = object moves > {r['threshold_m'] * 100:g} cm")
    for name in ("prior", "isotropic"):
        s = r[name]
        print(f"  {name:9s}  meaningful {100 * s['meaningful']:5.1f} %  "
              f"[95 % CI {100 * s['ci_low']:.1f}, {100 * s['ci_high']:.1f}]  "
              f"median move {100 * s['median_displacement_m']:.2f} cm  "
              f"actions at bounds {100 * s['actions_at_bounds']:.1f} %  ({s['executions']} executions)")
    h = r.get("heldout")
    if h is None:
        print("  held-out reconstruction: no dataset recorded in the model (pass --dataset)")
    elif "error" in h:
        print(f"  held-out reconstruction: {h['error']}")
    else:
        print(f"  held-out reconstruction MSE {h['recon_mse']:.5f} on {h['windows']} windows "
              f"(actions at bounds {100 * h['actions_at_bounds']:.1f} %)")
    f = r.get("fidelity")
    if f:
        print(f"  fidelity (oracle high level, {f['episodes']} episodes, last step / any step):")
        for name, x in [*f["per_demonstrator"].items(), ("pooled", f)]:
            print(f"    {name:15s} oracle {100 * x['oracle_success']:5.1f} % / "
                  f"{100 * x['oracle_success_any_step']:5.1f} %"
                  f"  demonstrator {100 * x['demonstrator_success']:5.1f} %  ratio {x['ratio']:.2f} "
                  f"[95 % CI {x['ratio_ci'][0]:.2f}, {x['ratio_ci'][1]:.2f}]  action MSE {x['action_mse']:.4f}")


def run(args: argparse.Namespace) -> int:
    import torch  # here, not at the top: building the CLI's parser must not pay torch's ~500 MB

    torch.set_num_threads(1)  # one env, batch-1 decoding: more threads only cost
    if args.out is not None:
        check_output_file(args.out, "--out")
    if args.dataset:
        from reskill_bench.data.dataset import read_metadata

        read_metadata(args.dataset)  # missing or corrupt: one line now, not after the analysis
    from reskill_bench.reskill import filmstrip

    filmstrip.check_paths(args.filmstrip, args.filmstrip_video)
    result = evaluate_skills(args.model, args.task, samples=args.samples,
                             skills_per_episode=args.skills_per_episode, threshold=args.threshold,
                             seed=args.seed, object_name=args.object, dataset=args.dataset,
                             progress=not args.no_progress and not args.json and sys.stderr.isatty(),
                             fidelity_episodes=args.fidelity_episodes)
    if args.filmstrip:
        result["filmstrip"] = filmstrip.for_skills_eval(args)
    if args.out:
        atomic_write_json(args.out, result)
    if args.json:
        print(json.dumps(result, indent=2, default=lambda x: float(x) if isinstance(x, np.floating) else str(x)))
    else:
        _print_human(result)
        if args.filmstrip:
            print(filmstrip.summary_line(result["filmstrip"]))
    return 0
