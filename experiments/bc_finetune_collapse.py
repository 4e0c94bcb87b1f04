"""Why ``bc-finetune`` (rl=sac) loses its clone in its first SAC updates, arm by arm.

    python experiments/bc_finetune_collapse.py [--task fetch-table-cleanup] [--arms defaults,alpha0,alpha-off,warmup]
        [--steps 15000] [--json out.json]

In ``results/cpu-paper`` the fine-tuned actor starts from the clone (at env step 0, Table Cleanup 0.80 and
Slippery Push 0.45 on the machine that ran it) and reads 0.00 at 10k on every seed. Its first
``learning_starts`` (5,000) env steps make no update (their actions are the clone's, with exploration noise),
so the loss happens in the SAC updates after them. The arms separate the suspects, each from the same seed:

- ``defaults``: the method as the sweep runs it (SB3's ``ent_coef="auto"``, alpha starting at 1.0);
- ``alpha0``: alpha starting at ``--alpha0`` (default 0.01), still tuned automatically;
- ``alpha-off``: no entropy term at all (alpha fixed at 0): the actor only climbs its critic;
- ``warmup``: the critic (and alpha) learn alone for ``--warmup-updates`` updates before the actor moves.

Each arm builds the ``bc-finetune`` agent exactly as a trial does (the method's config, the BC policy from
the artifact store, :meth:`build_agent`), trains it in segments and, after each, evaluates it with the trial
runner's protocol (fixed evaluation seeds, deterministic actions, success at the last step). It also
measures how far the deterministic action has moved from the clone's: the RMS difference, overall and per
action dimension, over the skill states the clone itself visits in the first evaluation episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

ARMS = ("defaults", "alpha0", "alpha-off", "warmup")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="fetch-table-cleanup")
    p.add_argument("--steps", type=int, default=15_000, help="env steps per arm")
    p.add_argument("--at", default="5000,6000,7500,10000,15000",
                   help="env steps after which to evaluate (step 0 is always evaluated)")
    p.add_argument("--alpha0", type=float, default=0.01, help="initial entropy weight of the second arm")
    p.add_argument("--warmup-updates", type=int, default=5000,
                   help="critic-only updates of the third arm before the actor may move")
    p.add_argument("--arms", default=",".join(ARMS), help="which arms to run, comma-separated")
    p.add_argument("--eval-episodes", type=int, default=20, help="the cpu-paper sweep's 20")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="also write the figures to this file")
    args = p.parse_args()
    arms = args.arms.split(",")
    if unknown := sorted(set(arms) - set(ARMS)):
        p.error(f"unknown arm(s) {', '.join(unknown)}; the arms are {', '.join(ARMS)}")
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import numpy as np
    import torch

    from reskill_bench.runner import EVAL_SEED_BASE, evaluate, seed_everything
    from reskill_bench.trial import TrialConfig, resolve, resolve_artifacts

    torch.set_num_threads(1)
    trial = resolve(TrialConfig(task=args.task, method="bc-finetune"))  # the method as a sweep builds it
    task, method, config = trial.task, trial.method, trial.method_config
    arts = resolve_artifacts(trial.artifacts())
    print(f"BC policy: {arts['bc_policy']}", flush=True)
    marks = sorted({int(s) for s in args.at.split(",") if int(s) <= args.steps} | {args.steps})

    def rollout_states(agent, n: int) -> np.ndarray:
        """Skill states the agent visits in the first n evaluation episodes (the evaluation seeds)."""
        env, out = task.make(), []
        for i in range(n):
            obs, _ = env.reset(seed=EVAL_SEED_BASE + i)
            done = False
            while not done:
                out.append(env.unwrapped.skill_state(obs).astype(np.float32))
                obs, _, term, trunc, _ = env.step(agent.act(obs))
                done = term or trunc
        return np.stack(out)

    def actor_actions(agent, states: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return agent.model.actor(torch.from_numpy(states), deterministic=True).numpy()

    def freeze_actor(model, updates: int) -> None:
        """No actor step for the model's first `updates` SAC updates (the critic, and alpha, still learn)."""
        opt, step = model.actor.optimizer, model.actor.optimizer.step

        def gated(*a, **k):
            if model._n_updates >= updates:
                return step(*a, **k)
            return None

        opt.step = gated

    results: dict[str, list[dict]] = {}
    labels = {"defaults": "defaults (alpha from 1.0)", "alpha0": f"alpha from {args.alpha0:g}",
              "warmup": f"actor still {args.warmup_updates} updates", "alpha-off": "alpha 0 (no entropy term)"}
    for name in arms:
        arm = labels[name]
        seed_everything(args.seed)
        agent = method.build_agent(task, config, args.seed, arts, task.make)
        if name == "alpha0":
            with torch.no_grad():
                agent.model.log_ent_coef.fill_(math.log(args.alpha0))
        if name == "alpha-off":  # SB3 reads a fixed ent_coef_tensor when there is no alpha optimizer
            agent.model.ent_coef_optimizer = None
            agent.model.ent_coef_tensor = torch.tensor(0.0)
        if name == "warmup":
            freeze_actor(agent.model, args.warmup_updates)
        states = rollout_states(agent, min(args.eval_episodes, 10))
        clone = actor_actions(agent, states)
        eval_env = task.make()  # one per arm, as the runner keeps one: evaluate() reseeds every episode
        rows, done, t0 = [], 0, time.perf_counter()
        for mark in [0, *marks]:
            if mark > done:
                agent.learn(mark - done)
                done = mark
            r = evaluate(agent, eval_env, args.eval_episodes)
            sq = (actor_actions(agent, states) - clone) ** 2
            drift, per_dim = float(np.sqrt(sq.mean())), [round(float(v), 3) for v in np.sqrt(sq.mean(axis=0))]
            model = agent.model  # the alpha SB3's update uses: the tuned one, or the fixed tensor without an optimizer
            alpha = float(torch.exp(model.log_ent_coef).item() if model.ent_coef_optimizer is not None
                          else model.ent_coef_tensor)
            with torch.no_grad():
                _, log_std = agent.model.actor.get_action_dist_params(torch.from_numpy(states))[:2]
            std = float(log_std.exp().mean())
            row = {"env_steps": done, "success": r["success_rate"], "drift_rms": round(drift, 4),
                   "drift_per_dim": per_dim, "alpha": round(alpha, 4), "std": round(std, 4),
                   "wall_s": round(time.perf_counter() - t0, 1)}
            rows.append(row)
            print(f"{arm:<28} {done:>6} steps  success {row['success']:.2f}  action drift {drift:.3f} {per_dim}  "
                  f"alpha {alpha:.3f}  std {std:.3f}  ({row['wall_s']} s)", flush=True)
        results[arm] = rows
    print(f"\n{task.name}, seed {args.seed}, {args.eval_episodes} evaluation episodes; drift = RMS of "
          f"(actor - clone) deterministic actions on {len(states)} states the clone visits")
    for arm, rows in results.items():
        print(f"  {arm:<28} " + "  ".join(f"{r['env_steps'] / 1000:g}k {r['success']:.2f}" for r in rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"task": task.name, "seed": args.seed, "eval_episodes": args.eval_episodes,
                       "arms": results}, f, indent=1)


if __name__ == "__main__":
    main()
