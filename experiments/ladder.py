"""The learnability ladder: does each method, as implemented here, learn where it must?

Writes ``results/ladder/ladder.json``. The rungs' sweep specs are ``experiments/specs/ladder-*.yaml`` (``specs/``
below); they are not shipped with the package, so ``--run`` passes them to ``reskill-bench sweep`` by path.

Each rung is a measured claim with a fixed target; a missed rung stays in the file as missed, with what was
measured. The rungs:

1. skill fidelity (read from ``results/ladder/fidelity.json``, written by ``experiments/fidelity.py``): the
   default profile's skills, driven by a demonstrator oracle, keep >= 85 % of the demonstrators' success;
2. ``reskill-no-residual`` on the no-shift control task ``fetch-push-control``: >= 60 % final success within
   300k env steps (``specs/ladder-control.yaml``);
3. ``reskill`` and ``reskill-no-residual`` on ``fetch-slippery-push``, 1M env steps: ReSkill's final-success
   IQM >= 0.5, and ReSkill >= the no-residual ablation once the gate is open (``specs/ladder-slippery.yaml``);
4. the meaningful-skill ratio of the skills executed in the first 20k env steps of RL, flow prior against
   isotropic (``reskill-no-prior``), for the paper and the released skill configs
   (``specs/ladder-meaningful.yaml``); the paper reports > 45 % against < 1 %.

Then one rung per baseline, on a task where the method is known to work, so a row that loses in a table
says something about the method and not about a broken implementation:

5. ``sac-her`` on ``fetch-push-stock``: >= 80 % final success within 1M env steps (``specs/ladder-sac.yaml``),
   and, since a 1M trial costs 10-12 core-hours on a CPU, its figure on ``fetch-reach-stock`` within 20k
   against >= 90 % of its own (``specs/ladder-sac-reach.yaml``): a broken SAC + HER fails that too;
6. ``ppo`` on ``fetch-reach-stock`` (FetchReach-v4): >= 90 % within 200k (``specs/ladder-reach.yaml``), and its
   figure on the dense-reward twin ``fetch-reach-dense-stock`` (``specs/ladder-reach-dense.yaml``);
7. ``hac`` on ``fetch-reach-stock``: >= 90 % within 100k, and its figure on ``fetch-push-control``
   (``specs/ladder-hac.yaml``);
8. ``spirl`` and 9. ``parrot`` on ``fetch-push-control``: >= 50 % within 300k, from rung 2's demonstrations
   and artifact profile (``specs/ladder-baselines.yaml``);
10. the BC policy alone (``bc-finetune`` at step 0) on ``fetch-place-multigoal``: >= 80 % of the
    demonstrators' success there (``specs/ladder-bc.yaml``; the demonstrators' figure from rung 1's file);
11. ``bc-finetune`` at step 0 on ``fetch-slippery-push``: >= 20 % and >= twice scratch SAC's step-0 figure;
12. ``scripted`` on every task with a demonstrator (``specs/ladder-scripted.yaml``): >= 90 % on the
    demonstration and control tasks, where the controllers were written to work; the downstream tasks'
    figures show what each shift does to them.

    python experiments/ladder.py --run 2,4      # run (or resume) those rungs' sweeps, then write the file
    python experiments/ladder.py --run 8        # rungs sharing a sweep (8, 9) run it once
    python experiments/ladder.py                # only read what is in results/ladder/ and write the file

Sweeps resume: complete trials are skipped, so a rung can be run in pieces across sessions.

Rungs 5, 9 and 11 are measured again on the SAC-based methods' SBX backend (``specs/ladder-sbx-*.yaml``,
``--run 5,9,11 --sbx``; docs/performance.md): each rung's ``sbx`` entry, with whether it lies within the SB3
figure's CI. The rung's own verdict stays SB3's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
LADDER = ROOT / "results" / "ladder"
#: the rungs' sweep specs (not shipped with the package: run by file path, ``--run``)
SPECS = ROOT / "experiments" / "specs"
SWEEPS = {2: "ladder-control", 3: "ladder-slippery", 4: "ladder-meaningful", 5: "ladder-sac", 6: "ladder-reach",
          7: "ladder-hac", 8: "ladder-baselines", 9: "ladder-baselines", 10: "ladder-bc", 11: "ladder-bc",
          12: "ladder-scripted"}
#: sweeps a rung reads besides its own, for a second figure (rung 5's has a target of its own, rung 6's none)
EXTRA_SWEEPS = {5: "ladder-sac-reach", 6: "ladder-reach-dense"}
#: the SBX backend's sweeps (backend=sbx, docs/performance.md): each rung's figure again, on the other backend
SBX_SWEEPS = {5: ("ladder-sbx-push", "ladder-sbx-reach"), 9: ("ladder-sbx-parrot",), 11: ("ladder-sbx-bc",)}
FIDELITY_TARGET = 0.85


def _stats():
    from reskill_bench.analysis import stats

    return stats


def _runs(sweep: str) -> tuple[Any, list[Any]]:
    from reskill_bench.analysis.curves import load_runs

    path = LADDER / sweep
    if not (path / "sweep.yaml").exists():
        return None, []
    return load_runs(path)


def _final(runs, label: str) -> np.ndarray:
    return np.array([r.final_success for r in runs if r.label == label and r.status == "complete"])


def _iqm_ci(values: np.ndarray) -> tuple[float, list[float]]:
    st = _stats()
    if len(values) == 0:
        return float("nan"), [float("nan"), float("nan")]
    est = st.iqm_ci([values])
    return float(est.value), [float(est.lo), float(est.hi)]


def rung_fidelity() -> dict[str, Any]:
    path = LADDER / "fidelity.json"
    rung: dict[str, Any] = {"rung": 1, "name": "skill fidelity (oracle / demonstrator success, fetch-place-multigoal)",
                            "method": "skill model (default profile)", "task": "fetch-place-multigoal",
                            "target": FIDELITY_TARGET, "source": "results/ladder/fidelity.json"}
    if not path.exists():
        return {**rung, "measured": None, "ci": None, "seeds": None, "env_steps": 0, "passed": False,
                "note": "not measured: run experiments/fidelity.py"}
    doc = json.loads(path.read_text())
    t = doc["tasks"]["fetch-place-multigoal"]
    rung = {**rung, "measured": t["ratio"], "ci": t["ratio_ci"], "seeds": 1, "episodes": t["episodes"],
            "env_steps": 0, "passed": bool(t["ratio"] >= FIDELITY_TARGET),
            "oracle_success": t["oracle_success"], "demonstrator_success": t["demonstrator_success"]}
    hook = doc.get("demo_tasks", {}).get("fetch-hook", {}).get("default")
    if hook:  # the hook skills: the same bar, their own figure (the rung's verdict stays the block's)
        h = hook["tasks"]["fetch-hook"]
        rung["hook"] = {"task": "fetch-hook", "measured": h["ratio"], "ci": h["ratio_ci"], "env_steps": 0,
                        "target": FIDELITY_TARGET, "passed": bool(h["ratio"] >= FIDELITY_TARGET),
                        "oracle_success": h["oracle_success"], "demonstrator_success": h["demonstrator_success"],
                        "downstream": {k: v["ratio"] for k, v in hook["tasks"].items() if k != "fetch-hook"}}
    return rung


def rung_control() -> dict[str, Any]:
    info, runs = _runs(SWEEPS[2])
    vals = _final(runs, "reskill-no-residual")
    m, ci = _iqm_ci(vals)
    return {"rung": 2, "name": "reskill-no-residual on the no-shift control task", "method": "reskill-no-residual",
            "task": "fetch-push-control", "target": 0.6, "measured": m, "ci": ci, "seeds": int(len(vals)),
            "env_steps": int(info.env_steps) if info else 300_000, "statistic": "final-success IQM over seeds",
            "per_seed": vals.tolist(), "passed": bool(len(vals) >= 3 and m >= 0.6)}


def rung_slippery() -> dict[str, Any]:
    from reskill_bench.reskill.config import PAPER

    info, runs = _runs(SWEEPS[3])
    full, nores = _final(runs, "reskill"), _final(runs, "reskill-no-residual")
    m, ci = _iqm_ci(full)
    m0, ci0 = _iqm_ci(nores)
    # "After the gate opens": evaluations from the step where w reaches 0.5 (warm-up + C) to the end.
    open_at = PAPER.warmup_steps + PAPER.gate_C

    def after_gate(label: str) -> float:
        xs = [float(np.mean(r.success[r.steps >= open_at])) for r in runs
              if r.label == label and r.status == "complete" and np.any(r.steps >= open_at)]
        return float(np.mean(xs)) if xs else float("nan")

    a, a0 = after_gate("reskill"), after_gate("reskill-no-residual")
    passed = bool(len(full) >= 3 and m >= 0.5 and a >= a0)
    return {"rung": 3, "name": "reskill on the released-equivalent Slippery Push (and >= no-residual once gated in)",
            "method": "reskill", "task": "fetch-slippery-push", "target": 0.5, "measured": m, "ci": ci,
            "seeds": int(len(full)), "env_steps": int(info.env_steps) if info else 1_000_000,
            "statistic": "final-success IQM over seeds", "per_seed": full.tolist(),
            "no_residual": {"measured": m0, "ci": ci0, "per_seed": nores.tolist()},
            "mean_success_after_gate": {"reskill": a, "reskill-no-residual": a0, "from_env_step": open_at},
            "passed": passed}


def rung_meaningful() -> dict[str, Any]:
    info, runs = _runs(SWEEPS[4])
    out: dict[str, Any] = {}
    for label in ("prior-paper", "isotropic-paper", "prior-released", "isotropic-released"):
        vals = np.array([r.meaningful for r in runs if r.label == label and r.status == "complete"], dtype=float)
        vals = vals[np.isfinite(vals)]
        mean = float(vals.mean()) if len(vals) else float("nan")
        out[label] = {"mean": mean, "per_seed": vals.tolist()}
    # The paper's contrast: > 45 % meaningful with the prior, < 1 % isotropic; reported for both configs.
    contrast = {cfg: bool(out[f"prior-{cfg}"]["mean"] > 0.45 and out[f"isotropic-{cfg}"]["mean"] < 0.01)
                for cfg in ("paper", "released")}
    return {"rung": 4, "name": "meaningful skills in the first 20k env steps of RL: flow prior vs isotropic",
            "method": "reskill-no-residual (prior: flow | none)", "task": "fetch-slippery-push",
            "target": "prior > 0.45 and isotropic < 0.01 (the paper's figures)",
            "measured": {k: v["mean"] for k, v in out.items()}, "ci": None,
            "seeds": min((len(v["per_seed"]) for v in out.values()), default=0),
            "env_steps": int(info.env_steps) if info else 20_000, "per_config": out,
            "definition": "a skill is meaningful when the block moves > 1 cm during its 10 steps (docs/methods.md)",
            "paper_contrast_appears": contrast, "passed": bool(any(contrast.values()))}


def _success_at(runs, label: str, task: str, step: int) -> np.ndarray:
    """Per complete run: the success rate of the last evaluation at or before ``step``."""
    out = []
    for r in runs:
        if r.label == label and r.task == task and r.status == "complete" and np.any(r.steps <= step):
            out.append(float(r.success[r.steps <= step][-1]))
    return np.array(out)


def _partial(sweep: str, runs, label: str, task: str) -> list[dict[str, Any]]:
    """Unfinished runs' last logged evaluation (metrics.csv, no summary.json yet): progress, not a measurement."""
    from reskill_bench.analysis.curves import read_metrics

    out = []
    for r in runs:
        metrics = LADDER / sweep / r.path / "metrics.csv"
        if r.label == label and r.task == task and r.status != "complete" and metrics.exists():
            last = read_metrics(metrics).dropna(subset=["success_rate"]).iloc[-1]
            out.append({"seed": r.seed, "env_steps": int(last["env_steps"]),
                        "success_rate": float(last["success_rate"])})
    return out


def rung_final(k: int, method: str, task: str, target: float, steps: int, why: str) -> dict[str, Any]:
    """A baseline's rung: final-success IQM over seeds (evaluation at ``steps``) against ``target``."""
    info, runs = _runs(SWEEPS[k])
    vals = _success_at(runs, method, task, steps)
    m, ci = _iqm_ci(vals)
    seeds = len(info.seeds) if info else None
    rung = {"rung": k, "name": f"{method} on {task}: final success within {steps:,} env steps",
            "method": method, "task": task, "target": target, "measured": m, "ci": ci, "seeds": int(len(vals)),
            "env_steps": steps, "statistic": "IQM over seeds of the success rate evaluated at env_steps",
            "per_seed": vals.tolist(), "why_this_task": why, "sweep": f"experiments/specs/{SWEEPS[k]}.yaml",
            "passed": bool(len(vals) >= 2 and m >= target)}
    if not len(vals):
        rung["note"] = f"not measured: run python experiments/ladder.py --run {k}"
        partial = _partial(SWEEPS[k], runs, method, task)
        if partial:
            rung["partial"] = partial
            rung["note"] += "; unfinished runs' last evaluations: " + ", ".join(
                f"seed {p['seed']} {p['success_rate']:.2f} at {p['env_steps']:,}" for p in partial)
    elif seeds and len(vals) < seeds:
        rung["note"] = f"{len(vals)} of the sweep's seeds complete"
    return rung


def _second_figure(sweep: str, method: str, task: str, steps: int, target: float | None = None) -> dict[str, Any]:
    """A rung's figure besides its own: final-success IQM of ``method`` on ``task`` at ``steps`` from ``sweep``;
    with a ``target``, whether it passed it (which leaves the rung's own verdict as it is)."""
    _, runs = _runs(sweep)
    vals = _success_at(runs, method, task, steps)
    m, ci = _iqm_ci(vals)
    figure = {"task": task, "measured": m, "ci": ci, "per_seed": vals.tolist(), "env_steps": steps,
              "target": target, "sweep": f"experiments/specs/{sweep}.yaml"}
    if target is not None:
        figure["passed"] = bool(len(vals) >= 2 and m >= target)
        if not len(vals):
            figure["partial"] = _partial(sweep, runs, method, task)
    return figure


def _beside(figure: dict[str, Any], ci) -> dict[str, Any]:
    """An SBX figure, with whether it lies within the SB3 figure's CI (None while either is unmeasured)."""
    m = figure["measured"]
    ok = None if ci is None or any(np.isnan(c) for c in ci) or np.isnan(m) else bool(ci[0] <= m <= ci[1])
    return {**figure, "backend": "sbx", "within_sb3_ci": ok}


def rung_sac() -> dict[str, Any]:
    rung = rung_final(5, "sac-her", "fetch-push-stock", 0.8, 1_000_000,
                      "published SB3 + HER results solve FetchPush in about 1M env steps")
    rung["reach_task"] = _second_figure(EXTRA_SWEEPS[5], "sac-her", "fetch-reach-stock", 20_000, target=0.9)
    push, reach = SBX_SWEEPS[5]
    rung["sbx"] = _beside(_second_figure(push, "sac-her-sbx", "fetch-push-stock", 1_000_000, target=0.8),
                          rung["ci"])
    rung["reach_task_sbx"] = _beside(_second_figure(reach, "sac-her-sbx", "fetch-reach-stock", 20_000, target=0.9),
                                     rung["reach_task"]["ci"])
    return rung


def rung_parrot() -> dict[str, Any]:
    rung = rung_final(9, "parrot", "fetch-push-control", 0.5, 300_000,
                      "no shift from the demonstrations: the behavioural prior alone can solve it")
    rung["sbx"] = _beside(_second_figure(SBX_SWEEPS[9][0], "parrot-sbx", "fetch-push-control", 300_000,
                                         target=0.5), rung["ci"])
    return rung


def rung_ppo() -> dict[str, Any]:
    rung = rung_final(6, "ppo", "fetch-reach-stock", 0.9, 200_000, "FetchReach is solved by flat PPO in published runs")
    rung["dense_reward_task"] = _second_figure(EXTRA_SWEEPS[6], "ppo", "fetch-reach-dense-stock", 100_000)
    return rung


def rung_hac() -> dict[str, Any]:
    rung = rung_final(7, "hac", "fetch-reach-stock", 0.9, 100_000,
                      "FetchReach is HAC's easiest Fetch task: subgoals are gripper positions")
    rung["control_task"] = _second_figure(SWEEPS[7], "hac", "fetch-push-control", 100_000)
    return rung


def _step0(runs, label: str, task: str) -> np.ndarray:
    return _success_at(runs, label, task, 0)


def rung_bc_alone() -> dict[str, Any]:
    _, runs = _runs(SWEEPS[10])
    vals = _step0(runs, "bc-finetune", "fetch-place-multigoal")
    m, ci = _iqm_ci(vals)
    fid = LADDER / "fidelity.json"
    demo = json.loads(fid.read_text())["tasks"]["fetch-place-multigoal"]["demonstrator_success"] if fid.exists() \
        else float("nan")
    ratio = m / demo if demo else float("nan")
    return {"rung": 10, "name": "the BC policy alone (bc-finetune at step 0) on its demonstration task",
            "method": "bc-finetune (step 0)", "task": "fetch-place-multigoal", "target": 0.8,
            "measured": ratio, "ci": [c / demo for c in ci] if demo else None, "seeds": int(len(vals)),
            "env_steps": 0, "statistic": "step-0 success IQM over seeds / the demonstrators' success",
            "bc_success": m, "bc_success_ci": ci, "per_seed": vals.tolist(), "demonstrator_success": demo,
            "demonstrator_source": "results/ladder/fidelity.json", "sweep": f"experiments/specs/{SWEEPS[10]}.yaml",
            "passed": bool(len(vals) >= 2 and ratio >= 0.8)}


def rung_bc_slippery() -> dict[str, Any]:
    _, runs = _runs(SWEEPS[11])
    vals = _step0(runs, "bc-finetune", "fetch-slippery-push")
    scratch = _step0(runs, "sac-her", "fetch-slippery-push")
    m, ci = _iqm_ci(vals)
    s0, _ = _iqm_ci(scratch)
    _, sbx_runs = _runs(SBX_SWEEPS[11][0])
    sbx = _step0(sbx_runs, "bc-finetune-sbx", "fetch-slippery-push")
    sbx_m, sbx_ci = _iqm_ci(sbx)
    sbx_figure = _beside({"task": "fetch-slippery-push", "measured": sbx_m, "ci": sbx_ci, "per_seed": sbx.tolist(),
                          "env_steps": 0, "sweep": f"experiments/specs/{SBX_SWEEPS[11][0]}.yaml"}, ci)
    return {"rung": 11, "name": "bc-finetune at step 0 on the shifted task, against scratch SAC at step 0",
            "sbx": sbx_figure,
            "method": "bc-finetune (step 0)", "task": "fetch-slippery-push",
            "target": ">= 0.2 and >= 2 x scratch SAC's step-0 success", "measured": m, "ci": ci,
            "seeds": int(len(vals)), "env_steps": 0, "statistic": "step-0 success IQM over seeds",
            "per_seed": vals.tolist(), "scratch_sac_her": {"measured": s0, "per_seed": scratch.tolist()},
            "sweep": f"experiments/specs/{SWEEPS[11]}.yaml",
            "passed": bool(len(vals) >= 2 and len(scratch) and m >= 0.2 and m >= 2 * s0)}


def rung_scripted() -> dict[str, Any]:
    from reskill_bench.tasks import get_task

    info, runs = _runs(SWEEPS[12])
    per_task: dict[str, Any] = {}
    for task in sorted({r.task for r in runs}):
        vals = _step0(runs, "scripted", task)
        m, ci = _iqm_ci(vals)
        per_task[task] = {"role": get_task(task).role, "measured": m, "ci": ci, "per_seed": vals.tolist()}
    where_it_must = {t: v for t, v in per_task.items() if v["role"] in ("demonstration", "control")}
    ok = bool(where_it_must) and all(len(v["per_seed"]) >= 2 and v["measured"] >= 0.9
                                     for v in where_it_must.values())
    return {"rung": 12, "name": "scripted demonstrators (noise-free) on every task that has one",
            "method": "scripted", "task": "every Fetch task with a demonstrator",
            "target": ">= 0.9 on the demonstration and control tasks",
            "measured": {t: v["measured"] for t, v in per_task.items()}, "ci": None,
            "seeds": min((len(v["per_seed"]) for v in per_task.values()), default=0), "env_steps": 0,
            "eval_episodes": int(info.eval_episodes) if info else None,
            "statistic": "success over the evaluation episodes, IQM over seeds", "per_task": per_task,
            "sweep": f"experiments/specs/{SWEEPS[12]}.yaml", "passed": ok}


def baseline_rungs() -> list[dict[str, Any]]:
    return [
        rung_sac(),
        rung_ppo(),
        rung_hac(),
        rung_final(8, "spirl", "fetch-push-control", 0.5, 300_000,
                   "no shift from the demonstrations: skills alone can solve it (rung 2)"),
        rung_parrot(),
        rung_bc_alone(),
        rung_bc_slippery(),
        rung_scripted(),
    ]


def _json_safe(x):
    """NaN (nothing measured) as null, so the file is strict JSON."""
    if isinstance(x, float) and np.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def _figure_text(measured) -> str:
    return "not measured" if measured is None or np.isnan(measured) else f"{measured:.3f}"


def run_sweeps(rungs: list[int], sbx: bool = False) -> None:
    names = [n for k in rungs for n in (SWEEPS[k], EXTRA_SWEEPS.get(k)) if n]
    if sbx:  # the SBX backend's sweeps only: its extra may not be installed
        names = [n for k in rungs for n in SBX_SWEEPS.get(k, ())]
    for name in dict.fromkeys(names):  # each sweep once, in rung order
        cmd = [sys.executable, "-m", "reskill_bench.cli", "sweep", str(SPECS / f"{name}.yaml"),
               "--out", str(LADDER / name)]
        print("+", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", default="", help="comma-separated rungs (2-12) whose sweeps to run or resume first")
    p.add_argument("--sbx", action="store_true",
                   help="with --run: run the SBX backend's sweeps of those rungs (5, 9, 11) instead of SB3's")
    p.add_argument("--out", default=str(LADDER / "ladder.json"))
    args = p.parse_args(argv)
    try:
        rungs = [int(x) for x in args.run.split(",") if x.strip()]
    except ValueError:
        print(f"--run {args.run!r}: expected rung numbers such as 2,4", file=sys.stderr)
        return 2
    if any(k not in SWEEPS for k in rungs):
        print(f"--run: rungs with sweeps are {', '.join(map(str, SWEEPS))}", file=sys.stderr)
        return 2
    run_sweeps(rungs, args.sbx)
    from reskill_bench.io import atomic_write_json

    ladder = [rung_fidelity(), rung_control(), rung_slippery(), rung_meaningful(), *baseline_rungs()]
    out = Path(args.out)
    atomic_write_json(out, _json_safe({"command": "python experiments/ladder.py", "rungs": ladder}))
    for r in ladder:
        measured = r["measured"]
        text = json.dumps(measured) if isinstance(measured, dict) else _figure_text(measured)
        print(f"rung {r['rung']} {'PASS' if r['passed'] else 'miss'}: {r['name']}: {text} (target {r['target']})")
        for key, fig in r.items():  # a second figure with a target of its own
            if isinstance(fig, dict) and "passed" in fig:
                print(f"  {key} {'PASS' if fig['passed'] else 'miss'}: {r['method']} on {fig['task']} within "
                      f"{fig['env_steps']:,} env steps: {_figure_text(fig['measured'])} (target {fig['target']})")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
