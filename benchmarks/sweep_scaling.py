"""Parallel efficiency of sweeps: the throughput of small trials at 1 against 2 concurrent trials.

One local Ray session (its start-up is excluded), the same four small PPO trials on Slippery Push run
once with --parallel 1 and once with --parallel 2, in interleaved order; prints trials/s of each and
the ratio (target >= 1.9x on a 2-core machine).

It also says where a shortfall comes from, from what each trial wrote: the mean time a trial spent
learning (``summary.json``'s ``wall_s``; longer at --parallel 2 means the two trials slow each other down:
shared caches, memory bandwidth, Ray's own processes) and the mean span from the trial's start
(``provenance.json``) to its summary (learning plus env construction, evaluation and checkpoints). What the
sweep took beyond its trials' spans run back to back (or two at a time) is the driver's and Ray's share.

The machine's own ceiling comes first: the same env stepped by one plain process, then by two at once
(no Ray, no learning), and the same for a SAC-sized network's updates. On a 2-vCPU virtual machine the two
vCPUs can share one physical core or its caches, and then no sweep driver can reach 2x; the sweep's ratio
is best read against that ceiling.

    python benchmarks/sweep_scaling.py [--trials 4] [--steps 3000] [--raw-steps 4000]
"""

from __future__ import annotations

import argparse
import json
import os
from datetime import datetime
import tempfile
import time
from pathlib import Path

import ray

from reskill_bench.sweep.driver import run_sweep
from reskill_bench.sweep.spec import SweepSpec


def spec(name: str, trials: int, steps: int) -> SweepSpec:
    return SweepSpec.model_validate({
        "name": name, "tasks": ["fetch-slippery-push"], "seeds": trials,
        "methods": {"ppo": {"set": {"n_steps": 500, "batch_size": 100, "n_epochs": 4, "net_arch": [64, 64]}}},
        "budget": {"env_steps": steps, "eval_every": steps, "eval_episodes": 5},
        "resources": {"cpus_per_trial": 1, "max_retries": 0},
    })


def _step_env(steps: int) -> float:
    """CPU-bound work of one trial without the learner: seconds to step Slippery Push ``steps`` times."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import numpy as np

    from reskill_bench.tasks import get_task

    env = get_task("fetch-slippery-push").make()
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 4))
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - t0


def _train_net(updates: int) -> float:
    """The other half of a trial's work: seconds for ``updates`` Adam steps of a SAC-sized critic (2 x 256
    ReLU, batch 256), forward and backward."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(32, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256), torch.nn.ReLU(),
                              torch.nn.Linear(256, 1))
    opt = torch.optim.Adam(net.parameters(), lr=3e-4)
    x, y = torch.randn(256, 32), torch.randn(256, 1)
    t0 = time.perf_counter()
    for _ in range(updates):
        loss = (net(x) - y).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return time.perf_counter() - t0


def raw_scaling(work, n: int) -> float:
    """Throughput of two plain processes doing ``work(n)`` at once over that of one alone: the machine's
    ceiling for that kind of work."""
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(work, [max(1, n // 20)] * 2)  # both workers import and warm up first
        one = pool.apply(work, (n,))
        two = pool.map(work, [n, n])
    return 2 * n / max(two) / (n / one)


def trial_times(out: Path) -> tuple[float, float]:
    """Mean learning seconds and mean start-to-summary seconds of the trials under a sweep's ``out``."""
    learn, span = [], []
    for summary in out.glob("runs/*/*/seed-*/summary.json"):
        learn.append(float(json.loads(summary.read_text())["wall_s"]))
        started = json.loads((summary.parent / "provenance.json").read_text())["started"]
        span.append(summary.stat().st_mtime - datetime.fromisoformat(started).timestamp())
    return sum(learn) / len(learn), sum(span) / len(span)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--raw-steps", type=int, default=4000, help="env steps per process for the machine's ceiling")
    args = p.parse_args()
    ceiling = raw_scaling(_step_env, args.raw_steps)
    nets = raw_scaling(_train_net, args.raw_steps // 2)
    print(f"the machine's ceiling: two plain processes at once give {ceiling:.2f}x one alone stepping the env, "
          f"{nets:.2f}x training a SAC-sized network")
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False, logging_level="ERROR",
             runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    rates: dict[int, list[float]] = {1: [], 2: []}
    times: dict[int, list[tuple[float, float, float]]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for k in (1, 2):
                out = Path(tmp) / f"p{k}-r{r}"
                t0 = time.perf_counter()
                result = run_sweep(spec(f"p{k}", args.trials, args.steps), out, parallel=k, progress=False,
                                   log=lambda m: None)
                dt = time.perf_counter() - t0
                assert len(result.completed) == args.trials and not result.failed
                rates[k].append(args.trials / dt)
                learn, span = trial_times(out)
                times[k].append((dt, learn, span))
                print(f"parallel {k}: {args.trials} trials in {dt:.1f} s -> {args.trials / dt:.3f} trials/s; "
                      f"a trial: {learn:.1f} s learning, {span:.1f} s from start to summary")
    ray.shutdown()
    best = {k: max(v) for k, v in rates.items()}
    print(f"throughput ratio 2 vs 1 concurrent trials: {best[2] / best[1]:.2f}x "
          f"({os.cpu_count()} CPUs, Ray start-up excluded); {best[2] / best[1] / ceiling:.2f} of the machine's "
          f"ceiling ({ceiling:.2f}x)")
    mean = {k: [sum(x[i] for x in v) / len(v) for i in range(3)] for k, v in times.items()}
    (_, learn1, span1), (_, learn2, span2) = mean[1], mean[2]
    print(f"  learning slows by {learn2 / learn1:.2f}x with two trials at once; a trial's start-to-summary "
          f"span by {span2 / span1:.2f}x")
    for k, (dt, _, span) in mean.items():
        outside = dt - span * args.trials / k
        print(f"  parallel {k}: {outside:.1f} s of {dt:.1f} s outside the trials' spans "
              f"(driver, Ray scheduling, worker start-up, the last wave's imbalance)")


if __name__ == "__main__":
    main()
