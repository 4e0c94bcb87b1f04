"""Peak resident memory and wall time of ``reskill-bench report`` over a synthetic 500-run sweep.

Writes a results directory shaped like a real sweep's (``sweep.yaml`` and ``runs/<task>/<method>/seed-<k>/``
with ``config.json``, ``metrics.csv``, ``summary.json`` and ``provenance.json``; ReSkill-like metrics with
28 columns, 51 evaluations per run at 1M env steps; one failed and one missing trial; an evaluation-only
method with a single evaluation), runs the report on it in a fresh subprocess and prints that process's
peak RSS (``ru_maxrss`` of the child, from ``os.wait4``: the same figure ``RUSAGE_CHILDREN`` gives for one
child) against the 500 MB target, and its wall time.

``--baseline PATH`` runs the report of another checkout (e.g. ``git worktree add /tmp/report-base HEAD``)
on the same sweep first and then checks that every file both wrote is byte-identical.

    python benchmarks/report_memory.py [--runs 500] [--baseline /tmp/report-base] [--keep DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_MB = 500.0
REPO = Path(__file__).resolve().parents[1]
TASKS = ["fetch-slippery-push", "fetch-table-cleanup", "fetch-pyramid-stack", "fetch-complex-hook",
         "fetch-push-control"]
METHODS = ["reskill", "reskill-no-residual", "reskill-no-prior", "spirl", "ppo", "sac", "bc-finetune", "hac",
           "parrot", "scripted"]
ENV_STEPS, EVAL_EVERY, EVAL_EPISODES = 1_000_000, 20_000, 20
COLUMNS = ["env_steps", "wall_s", "success_rate", "return_mean", "episode_length", "eval_episodes",
           "steps_per_s", "episodes", "updates", "gate_weight", "meaningful_skill_ratio",
           "meaningful_skills_counted", "train_return_mean", "train_success_rate"] + [
    f"hl/{k}" for k in ("pi_loss", "approx_kl", "clip_frac", "vf_loss", "entropy", "pi_epochs", "early_stop",
                        "explained_variance", "std_mean", "transitions", "return_target_mean",
                        "return_target_max", "return_target_min", "return_target_peak")]


def _curve(rng: np.random.Generator, speed: float, ceiling: float) -> tuple[np.ndarray, np.ndarray]:
    """Evaluation steps (overshooting the grid a little, as rollout-based agents do) and success rates
    in multiples of 1 / eval_episodes."""
    n = ENV_STEPS // EVAL_EVERY
    steps = np.r_[0, np.minimum(np.arange(1, n + 1) * EVAL_EVERY + rng.integers(0, 500, n), ENV_STEPS + 480)]
    p = ceiling / (1 + np.exp(-(steps / ENV_STEPS - speed) * 12))
    return steps, rng.binomial(EVAL_EPISODES, np.clip(p, 0, 1)) / EVAL_EPISODES


def _write_run(d: Path, task: str, method: str, seed: int, rng: np.random.Generator, status: str) -> int:
    d.mkdir(parents=True)
    config = {"task": task, "method": method, "seed": seed, "env_steps": ENV_STEPS, "eval_every": EVAL_EVERY,
              "eval_episodes": EVAL_EPISODES, "settings": {}, "method_config": {"name": "paper"},
              "artifacts": {"seed": 0}, "hash": hashlib.sha256(f"{task}{method}{seed}".encode()).hexdigest()[:16]}
    (d / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True) + "\n")
    (d / "provenance.json").write_text(json.dumps({"git_commit": "0" * 40, "git_dirty": False, "host": "synth",
                                                   "versions": {"reskill-bench": "0.1.0"}}, indent=2) + "\n")
    if status == "failed":
        (d / "summary.json").write_text(json.dumps({"status": "failed", "error": "RuntimeError: synthetic"}))
        return 0
    if method == "scripted":  # evaluation only: one evaluation at step 0
        steps, success = np.zeros(1, dtype=int), np.array([rng.binomial(EVAL_EPISODES, 0.9) / EVAL_EPISODES])
    else:
        speed = 0.2 + 0.6 * (METHODS.index(method) / len(METHODS)) + rng.normal(0, 0.05)
        steps, success = _curve(rng, speed, ceiling=float(rng.uniform(0.5, 1.0)))
    lines = [",".join(COLUMNS)]
    for i, (s, v) in enumerate(zip(steps, success)):
        extra = rng.normal(size=len(COLUMNS) - 11)
        meaningful = "nan" if i == 0 else f"{min(1.0, 0.3 + 0.001 * seed):.3f}"
        lines.append(",".join([str(int(s)), f"{i * 47.9:.3f}", repr(float(v)), f"{v * 50:.2f}", "50.0",
                               str(EVAL_EPISODES), "" if i == 0 else "417.5", f"{i * 400.0}", f"{i * 5.0}",
                               "0.0", meaningful, *(repr(float(x)) for x in extra)]))
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    summary = {"status": "complete", "env_steps": int(steps[-1]), "evaluations": len(steps),
               "final_success_rate": float(success[-1]), "meaningful_skill_ratio": 0.3, "wall_s": 900.0}
    (d / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return len(steps)


def make_sweep(root: Path, n_runs: int) -> Path:
    """A results directory of ``n_runs`` trials (tasks x methods x seeds, seeds filled up to ``n_runs``)."""
    seeds = max(1, -(-n_runs // (len(TASKS) * len(METHODS))))
    root.mkdir(parents=True)
    methods = "\n".join(f"  {m}: {{}}" for m in METHODS)
    (root / "sweep.yaml").write_text(
        f"name: synth-{n_runs}\ntasks: [{', '.join(TASKS)}]\nmethods:\n{methods}\nseeds: {seeds}\n"
        f"budget: {{env_steps: {ENV_STEPS}, eval_every: {EVAL_EVERY}, eval_episodes: {EVAL_EPISODES}}}\n")
    rng = np.random.default_rng(0)
    for t, task in enumerate(TASKS):
        for method in METHODS:
            for seed in range(seeds):
                if (t, method, seed) == (1, "spirl", 0):
                    continue  # a missing trial
                status = "failed" if (t, method, seed) == (2, "ppo", 1) else "complete"
                _write_run(root / "runs" / task / method / f"seed-{seed}", task, method, seed, rng, status)
    return root


def measure(repo: Path, sweep: Path, out: Path, extra: list[str]) -> tuple[float, float, str]:
    """Peak RSS (MB) and wall time (s) of one ``reskill-bench report`` of ``repo``'s code, and its stderr."""
    env = {**os.environ, "PYTHONPATH": str(repo), "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "reskill_bench.cli", "report", str(sweep), "--out", str(out), *extra]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stderr = proc.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"report of {repo} failed (exit {proc.returncode}):\n{stderr}")
    return usage.ru_maxrss / 1024.0, wall, stderr  # ru_maxrss is in KiB on Linux


def digests(out: Path) -> dict[str, str]:
    return {p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=500, help="trials in the synthetic sweep (default 500)")
    p.add_argument("--baseline", type=Path, default=None,
                   help="another checkout whose report is measured on the same sweep and compared byte for byte")
    p.add_argument("--keep", type=Path, default=None, help="write the sweep and the reports here (kept)")
    p.add_argument("--no-plots", action="store_true", help="tables only")
    args = p.parse_args()
    extra = ["--no-plots"] if args.no_plots else []
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        t0 = time.perf_counter()
        sweep = make_sweep(root / "sweep", args.runs)
        print(f"synthetic sweep: {args.runs} trials under {sweep} ({time.perf_counter() - t0:.1f} s to write)")
        print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
        results = {}
        for name, repo in ((("baseline", args.baseline.resolve()),) if args.baseline else ()) + (("this", REPO),):
            rss, wall, _ = measure(repo, sweep, root / f"out-{name}", extra)
            results[name] = rss
            verdict = "ok" if rss <= TARGET_MB else "over"
            print(f"{name:>8} ({repo}): peak RSS {rss:7.1f} MB (target <= {TARGET_MB:.0f} MB: {verdict}), "
                  f"wall {wall:5.1f} s")
        if args.baseline:
            a, b = digests(root / "out-baseline"), digests(root / "out-this")
            differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
            print(f"outputs: {len(b)} files; " + ("byte-identical to the baseline" if not differ else
                                                  f"{len(differ)} differ: {', '.join(differ)}"))
            print(f"peak RSS ratio this/baseline: {results['this'] / results['baseline']:.2f}")
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
