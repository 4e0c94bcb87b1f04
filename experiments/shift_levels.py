"""Each severity level of a shift sweep, before any RL: the demonstrator's and the skills' oracle success.

For every task of a sweep spec (the shift axes are task variants, ``BASE@PARAM=VALUE``) this measures, on
the same reset seeds, the task's noise-free scripted demonstrator and the closed-loop oracle of the skill
model the spec's ReSkill trials use (the demonstrator chooses, the decoded skills act:
:func:`reskill_bench.reskill.fidelity.measure_fidelity`), and writes ``<out>/levels.json``, which
``reskill-bench report`` joins to its dose-response table (:mod:`reskill_bench.analysis.shift`).

The skill model is resolved as the sweep resolves it: imported from ``<out>/artifacts/`` when shipped
there, else taken from the cache, else built (which collects its dataset and trains it: tens of minutes).

    python experiments/shift_levels.py shift-fetch --out results/shift/fetch
    python experiments/shift_levels.py shift-metaworld --out results/shift/metaworld --episodes 100

Re-running measures again every level the spec names and keeps the entries of levels it no longer names.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path

import torch

import reskill_bench  # noqa: F401
from reskill_bench.io import atomic_write_json
from reskill_bench.reskill.build import MODEL_FILE
from reskill_bench.reskill.fidelity import measure_fidelity
from reskill_bench.reskill.model import load_skill_model
from reskill_bench.runner import git_state
from reskill_bench.trial import resolve_artifacts
from reskill_bench.store import ArtifactStore
from reskill_bench.sweep.driver import import_shipped
from reskill_bench.sweep.spec import expand, load_spec, trial_artifacts

FORMAT, VERSION = "reskill-bench/shift-levels", 1


def skill_model_of(trials, task: str, store: ArtifactStore) -> Path | None:
    """The built skill model's directory (named by its key) of the first trial on ``task`` that uses one."""
    for trial in trials:
        if trial.task != task:
            continue
        specs = trial_artifacts(trial)
        if "skill_model" in specs:
            path = resolve_artifacts({"skill_model": specs["skill_model"]}, store)["skill_model"]
            return Path(path)
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", help="a sweep spec file or the name of a shipped one")
    ap.add_argument("--out", type=Path, required=True, help="the sweep's results directory")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="first reset seed")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    spec, _ = load_spec(args.spec)
    trials = expand(spec)
    tasks = list(dict.fromkeys(t.task for t in trials))
    store = ArtifactStore()
    import_shipped(args.out, store, lambda msg: print(msg, file=sys.stderr))
    target = args.out / "levels.json"
    doc = json.loads(target.read_text()) if target.is_file() else {}
    levels = dict(doc.get("levels", {})) if doc.get("episodes") == args.episodes else {}
    for task in tasks:
        path = skill_model_of(trials, task, store)
        if path is None:
            print(f"{task}: no trial of the spec uses a skill model; skipped", file=sys.stderr)
            continue
        model = load_skill_model(path / MODEL_FILE)
        fid = measure_fidelity(model, task, episodes=args.episodes, seed=args.seed)
        levels[task] = {"demonstrator": fid["demonstrator_success"], "oracle": fid["oracle_success"],
                        "ratio": None if math.isnan(fid["ratio"]) else fid["ratio"],
                        "ratio_ci": None if math.isnan(fid["ratio"]) else fid["ratio_ci"],
                        "skill_model": path.name}
        print(f"{task}: demonstrator {fid['demonstrator_success']:.2f}, oracle {fid['oracle_success']:.2f}",
              flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        commit, dirty = git_state(Path(__file__).resolve().parents[1])
        atomic_write_json(target, {"format": FORMAT, "version": VERSION, "episodes": args.episodes,
                                   "seed": args.seed, "command": shlex.join(["python", *sys.argv]),
                                   "git_commit": commit, "git_dirty": dirty, "levels": levels})
    return 0


if __name__ == "__main__":
    sys.exit(main())
