"""Sanity check for ``bc-finetune``: does it start above the scratch baselines on fetch-slippery-push?

An experiment, not a CI test. Builds the demonstration dataset (``--episodes`` on fetch-place-multigoal) and the
BC policy through the artifact store exactly as a trial does, then evaluates, with the trial runner's
protocol (fixed evaluation seeds, deterministic actions, success at the last step), at env step 0:

- ``bc-finetune`` (rl=sac and rl=ppo: the fine-tuned actor before any RL update is the BC policy),
- ``sac`` and ``ppo`` from scratch (freshly initialised),
- and, for reference, ``scripted`` (the push demonstrator itself on the slippery table).

Optionally (``--finetune-steps``) continues bc-finetune (rl=sac) and sac from scratch for that many env
steps and evaluates again.

    nice -n 10 .venv/bin/python experiments/sanity_bc_finetune.py --episodes 500 --bc-epochs 30
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from reskill_bench.methods import ArtifactSettings, get_method
from reskill_bench.runner import evaluate, resolve_artifacts, seed_everything
from reskill_bench.tasks import get_task


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-slippery-push")
    p.add_argument("--episodes", type=int, default=500, help="demonstration episodes")
    p.add_argument("--bc-epochs", type=int, default=30)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--seeds", type=int, default=3, help="agent seeds per method")
    p.add_argument("--finetune-steps", type=int, default=0)
    args = p.parse_args()

    torch.set_num_threads(1)
    task = get_task(args.task)
    settings = ArtifactSettings(dataset_episodes=args.episodes, dataset_workers=args.workers,
                                skill_epochs=args.bc_epochs)
    rows = {}
    t0 = time.perf_counter()
    for label, name, over in [("bc-finetune (sac)", "bc-finetune", {"rl": "sac"}),
                              ("bc-finetune (ppo)", "bc-finetune", {"rl": "ppo"}),
                              ("sac (scratch)", "sac", {}), ("ppo (scratch)", "ppo", {}),
                              ("scripted", "scripted", {})]:
        method = get_method(name)
        config = method.make_config(over, task=task.name)
        arts = resolve_artifacts(method.artifacts(task, config, settings))
        if "bc_policy" in arts:
            manifest = json.loads((arts["bc_policy"] / "ARTIFACT.json").read_text())
            print(f"BC policy {arts['bc_policy']}: train MSE {manifest['untrained_train_mse']:.3f} -> "
                  f"{manifest['train_mse']:.3f}, val MSE {manifest['val_mse']:.3f}", flush=True)
        seeds = 1 if name == "scripted" else args.seeds
        rates = []
        for seed in range(seeds):
            seed_everything(seed)
            agent = method.build_agent(task, config, seed, arts, task.make)
            r = evaluate(agent, task.make(), args.eval_episodes)
            if args.finetune_steps and label in ("bc-finetune (sac)", "sac (scratch)"):
                agent.learn(args.finetune_steps)
                r["after_finetune"] = evaluate(agent, task.make(), args.eval_episodes)["success_rate"]
            rates.append(r)
        rows[label] = rates
        print(json.dumps({label: [{k: v for k, v in r.items() if k in ("success_rate", "return_mean",
                                                                        "after_finetune")} for r in rates]}),
              flush=True)
    print(f"\n{args.task}, step-0 success over {args.eval_episodes} fixed-seed episodes "
          f"(dataset {args.episodes} episodes, BC {args.bc_epochs} epochs; {time.perf_counter() - t0:.0f} s):")
    for label, rates in rows.items():
        s = [r["success_rate"] for r in rates]
        line = f"  {label:<20} mean {sum(s) / len(s):.3f}  per seed {s}"
        if "after_finetune" in rates[0]:
            line += f"  after {args.finetune_steps} steps {[r['after_finetune'] for r in rates]}"
        print(line)


if __name__ == "__main__":
    main()
