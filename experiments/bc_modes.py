"""Why the BC policy fails its rung: clone each demonstrator alone, and both together, side by side.

    python experiments/bc_modes.py [--epochs 40] [--eval-episodes 100] [--json out.json]

``fetch-place-multigoal`` is demonstrated by two controllers, one per episode, on the same goal
distribution: ``push`` (fingers closed, approach behind the block) and ``pick-and-place`` (open, grasp,
lift). From the same state the two act differently, so the mean action an MSE regressor learns from their
mixture may be neither. This script trains the harness's BC recipe (:func:`train_bc`, the SAC actor's tanh
head, the default profile's dataset from the artifact store) on the push episodes, the pick-and-place
episodes and all of them, and evaluates each clone with the trial runner's protocol (fixed evaluation
seeds, deterministic actions, success at the last step) against the two demonstrators.

If the single-mode clones succeed where the mixture does not, the mixture is what caps rung 10.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--epochs", type=int, default=None, help="BC epochs (default: the method's bc_epochs, 40)")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--task", default="fetch-place-multigoal")
    p.add_argument("--json", default=None, help="also write the figures to this file")
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import numpy as np
    import torch

    from reskill_bench.baselines.bc_finetune import BCConfig, train_bc
    from reskill_bench.baselines.scripted import ScriptedAgent
    from reskill_bench.data.dataset import load_dataset
    from reskill_bench.runner import evaluate
    from reskill_bench.trial import TrialConfig, resolve, resolve_artifacts

    torch.set_num_threads(1)
    trial = resolve(TrialConfig(task=args.task, method="bc-finetune"))  # the method as a sweep builds it
    task, config = trial.task, trial.method_config
    arts = resolve_artifacts(trial.artifacts())
    dataset = load_dataset(arts["dataset"])
    names = sorted({e.attrs["demonstrator"] for e in dataset.episodes})

    class Subset:  # what train_bc reads of a dataset: its episodes
        def __init__(self, episodes):
            self.episodes = episodes

    class CloneAgent:  # the BC policy on the task's skill-state projection, as bc-finetune's actor sees it
        def __init__(self, policy, project):
            self.policy, self.project = policy, project

        def reset_episode(self) -> None:
            pass

        def act(self, obs, deterministic: bool = True):
            x = torch.from_numpy(self.project(obs).astype(np.float32))
            with torch.no_grad():
                return self.policy(x[None])[0].numpy()

    bc = BCConfig(epochs=args.epochs or config.method.bc_epochs)
    rows: dict[str, dict] = {}
    for name in names:  # the demonstrators themselves, for the bar
        agent = ScriptedAgent(name, noise=0.0, seed=0)
        rows[f"demonstrator {name}"] = {"success": evaluate(agent, task.make(), args.eval_episodes)["success_rate"]}
        print(f"{'demonstrator ' + name:<40} success {rows[f'demonstrator {name}']['success']:.2f}", flush=True)
    for label, keep in [*((f"BC on {n} only", [n]) for n in names), ("BC on both (the artifact's recipe)", names)]:
        eps = [e for e in dataset.episodes if e.attrs["demonstrator"] in keep]
        t0 = time.perf_counter()
        policy, history = train_bc(Subset(eps), list(config.method.net_arch), True, bc)
        env = task.make()
        r = evaluate(CloneAgent(policy, env.unwrapped.skill_state), env, args.eval_episodes)
        rows[label] = {"success": r["success_rate"], "episodes": len(eps), "val_mse": history[-1]["val_mse"],
                       "train_s": round(time.perf_counter() - t0, 1)}
        print(f"{label:<40} success {r['success_rate']:.2f}  ({len(eps)} episodes, val MSE "
              f"{history[-1]['val_mse']:.4f}, {rows[label]['train_s']} s)", flush=True)
    print(f"\n{task.name}, {args.eval_episodes} fixed-seed episodes, BC {bc.epochs} epochs "
          f"({dataclasses.asdict(bc)}):")
    for label, row in rows.items():
        print(f"  {label:<40} {row['success']:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"task": task.name, "epochs": bc.epochs, "eval_episodes": args.eval_episodes,
                       "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
