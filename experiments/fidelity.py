"""Skill fidelity of an artifact profile's skill models: writes ``results/ladder/fidelity.json``.

For each profile (``default``, ``small``, and the released data recipe ``released-recipe``) the demonstration
dataset and the ReSkill skill model are built through the artifact store exactly as a sweep builds them (so
the figures describe the models the sweeps use), then the closed-loop oracle fidelity
(:mod:`reskill_bench.reskill.fidelity`) is measured on the model's demonstration task and on every task whose
skills come from it.

    python experiments/fidelity.py                               # default, small, released-recipe
    python experiments/fidelity.py --profiles small --episodes 20 --out /tmp/fidelity.json

    python experiments/fidelity.py --demo-task fetch-hook --profiles default   # the hook skills

The file holds the block skills' (``fetch-place-multigoal``) default profile entry at its top level
(``command``, ``profile``, ``dataset_episodes``, ``epochs``, ``train_minutes``, ``tasks``) and every other
profile under ``profiles``; another demonstration task's entries go under ``demo_tasks.<task>.<profile>``.
Re-running a profile replaces only its own entry.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import torch

import reskill_bench  # noqa: F401
from reskill_bench.data.collect import RELEASED_RECIPE
from reskill_bench.io import atomic_write_json
from reskill_bench.methods import ARTIFACT_PROFILES, get_method
from reskill_bench.runner import resolve_artifacts
from reskill_bench.reskill.build import MODEL_FILE
from reskill_bench.reskill.fidelity import measure_fidelity
from reskill_bench.reskill.model import load_skill_model
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task, list_tasks

#: profile name -> (artifact profile, changes to its settings)
PROFILES = {
    "default": ("default", {}),
    "small": ("small", {}),
    "released-recipe": ("default", dict(RELEASED_RECIPE)),
}
THRESHOLD = 0.85  # the default profile's bar: oracle / demonstrator success on the demonstration task
#: the demonstration task whose entries the file's top level holds (the others: under demo_tasks)
TOP_LEVEL_TASK = "fetch-place-multigoal"


def build_model(demo_task: str, profile: str, settings_changes: dict[str, Any], store: ArtifactStore,
                method_settings: dict[str, Any]) -> tuple[Path, Any, Any]:
    """Dataset and skill model of ``profile`` for skills of ``demo_task``, through the store."""
    downstream = next(t for t in list_tasks() if t.skills_from == demo_task)
    method = get_method("reskill")
    config = method.make_config(method_settings, task=downstream.name)
    settings = dataclasses.replace(ARTIFACT_PROFILES[profile], **settings_changes)
    paths = resolve_artifacts(method.artifacts(downstream, config, settings), store)
    return Path(paths["skill_model"]) / MODEL_FILE, settings, config


def measure_profile(name: str, demo_task: str, episodes: int, seed: int, store: ArtifactStore,
                    method_settings: dict[str, Any]) -> dict[str, Any]:
    profile, changes = PROFILES[name]
    t0 = time.perf_counter()
    model_path, settings, config = build_model(demo_task, profile, changes, store, method_settings)
    model = load_skill_model(model_path)
    epochs = settings.skill_epochs or config.skills.epochs
    tasks = [demo_task] + [t.name for t in list_tasks() if t.skills_from == demo_task and t.demonstrators]
    out: dict[str, Any] = {
        "profile": name, "artifact_profile": profile, "dataset_episodes": settings.dataset_episodes,
        "episode_end": settings.episode_end, "noise_period": settings.noise_period, "epochs": epochs,
        "skill_config": config.skills.name, "train_minutes": round(float(model.meta.get("train_wall_s", 0)) / 60, 2),
        "train_windows": model.meta.get("train_windows"), "val_recon": model.meta.get("final", {}).get("val_recon"),
        "fidelity_episodes_per_demonstrator": episodes, "seed": seed, "tasks": {},
    }
    for task in tasks:
        t = time.perf_counter()
        r = measure_fidelity(model, task, episodes=episodes, seed=seed)
        out["tasks"][task] = r
        print(f"[{name}] {task}: oracle {r['oracle_success']:.3f} (any step {r['oracle_success_any_step']:.3f}) "
              f"demonstrator {r['demonstrator_success']:.3f} ratio {r['ratio']:.2f} "
              f"[{r['ratio_ci'][0]:.2f}, {r['ratio_ci'][1]:.2f}] action MSE {r['action_mse']:.4f} "
              f"({time.perf_counter() - t:.0f} s)", flush=True)
    ratio = out["tasks"][demo_task]["ratio"]
    out["passed"] = bool(ratio >= THRESHOLD) if name == "default" else None
    out["wall_minutes"] = round((time.perf_counter() - t0) / 60, 2)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--profiles", default="default,small,released-recipe",
                   help=f"comma-separated, of {', '.join(PROFILES)}")
    p.add_argument("--demo-task", default="fetch-place-multigoal")
    p.add_argument("--episodes", type=int, default=100, help="oracle episodes per demonstrator and task")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch threads for skill-model training")
    p.add_argument("--cache", default=None, help="artifact store (default: the harness's cache)")
    p.add_argument("--out", default="results/ladder/fidelity.json")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = [n.strip() for n in args.profiles.split(",") if n.strip()]
    unknown = [n for n in names if n not in PROFILES]
    if unknown:
        print(f"unknown profile(s) {', '.join(unknown)}; known: {', '.join(PROFILES)}", file=sys.stderr)
        return 2
    get_task(args.demo_task)
    store = ArtifactStore(args.cache) if args.cache else ArtifactStore()
    out = Path(args.out)
    doc: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
    command = "python experiments/fidelity.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    for name in names:
        entry = {"command": command.strip(), **measure_profile(name, args.demo_task, args.episodes, args.seed, store,
                                                               {})}
        if args.demo_task != TOP_LEVEL_TASK:
            doc.setdefault("demo_tasks", {}).setdefault(args.demo_task, {})[name] = entry
        elif name == "default":
            doc = {**entry, "profiles": doc.get("profiles", {}), "demo_tasks": doc.get("demo_tasks", {})}
        else:
            doc.setdefault("profiles", {})[name] = entry
        atomic_write_json(out, doc)  # after every profile: a cut-off run keeps what it measured
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
