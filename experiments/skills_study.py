"""What the meaningful-skill contrast depends on: a grid of skill models, each measured the same way.

The paper reports > 45 % meaningful skills early in training with the state-conditioned flow prior and < 1 %
with z ~ N(0, I). Here the two are close (docs/methods.md, "Meaningful skills"), and the likely reason is
the latent space: after the default profile's 8 epochs the posterior means spread about 1 per dimension, so
N(0, I) draws land among the demonstrated skills. This study varies what sets that spread (beta and its
reduction, training length, dataset size) and measures, per model, on the same start states and seeds:

- the spread of the posterior means of 4,096 held-out demonstration windows
  (:func:`~reskill_bench.reskill.meaningful.latent_spread`: per-dimension std, mean norm, posterior width);
- how many N(0, I) draws fall outside the demonstrated skills, and as a reference how many prior draws do
  (:func:`~reskill_bench.reskill.meaningful.outside_fraction`: farther from every posterior mean than 95 %
  of the means are from their nearest other one; the prior's draws are taken at the windows' own s_0);
- meaningful skills from the prior and from N(0, I) on ``fetch-slippery-push``, 200 start states, skills
  chained for whole episodes (``reskill-bench skills-eval``'s analysis, with its threshold sweep);
- oracle fidelity on ``fetch-place-multigoal`` (last step, 100 episodes per demonstrator).

Every model is the one a ``reskill`` trial with the same settings would train (the same store entry), so
an RL check reuses it (``sweep`` with ``skills.beta`` etc. and the artifact profile's epochs/episodes).

    python experiments/skills_study.py                  # train and measure what is missing, then report
    python experiments/skills_study.py --only b1e-1-e8  # one model
    python experiments/skills_study.py --threads 2      # train on two cores (the same store entry: it resumes)
    python experiments/skills_study.py --report         # the table and plot from the committed rows only

Rows are ``results/skills-study/models/<label>.json``; a label whose row exists is not measured again.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

import reskill_bench  # noqa: F401
from reskill_bench.analysis.tables import markdown
from reskill_bench.io import atomic_write_csv, atomic_write_json, atomic_write_text
from reskill_bench.runner import git_state

OUT = Path("results/skills-study")
MEANINGFUL_TASK, FIDELITY_TASK = "fetch-slippery-push", "fetch-place-multigoal"
LATENT_WINDOWS, SAMPLES, FIDELITY_EPISODES, SEED = 4096, 200, 100, 0
FORMAT = "reskill-bench/skills-study"


@dataclass(frozen=True)
class StudyModel:
    """One skill model of the grid: the paper preset with the default profile's recipe (lr 1e-3, 256 x 256
    decoder), changed only in these fields."""

    label: str
    beta: float
    kl_reduction: str = "mean"
    epochs: int = 8
    episodes: int = 10_000

    def trial_settings(self) -> dict:
        return {"skills.beta": self.beta, "skills.kl_reduction": self.kl_reduction}


#: Cheapest first. 8 epochs on 10,000 episodes is the default profile (~11 CPU-minutes); 40 epochs is 5x;
#: the paper's 200 epochs (25x, 5-6 h here) outlast one ~2.5 h stretch of work: the training resumes from its last
#: finished epoch (the store keeps its state), so it takes two.
#: 1e-8 on a summed KL is the released code's beta, 1e-4 on a per-sample KL the paper preset's.
GRID = [
    StudyModel("b1e-4-e8", 1e-4),
    StudyModel("b1e-8sum-e8", 1e-8, "sum"),
    StudyModel("b1e-2-e8", 1e-2),
    StudyModel("b1e-1-e8", 1e-1),
    StudyModel("b1e-8sum-e40", 1e-8, "sum", epochs=40),
    StudyModel("b1e-4-e40", 1e-4, epochs=40),
    StudyModel("b1e-8sum-e8-n40k", 1e-8, "sum", episodes=40_000),
    StudyModel("b1e-8sum-e200", 1e-8, "sum", epochs=200),
]


def built(m: StudyModel, task: str = MEANINGFUL_TASK) -> tuple[Path, Path]:
    """``(skill-model directory, dataset file)`` in the store, collected and trained where missing. The
    dataset is built even when the model exists (a shipped one): the latent figures read its windows."""
    from reskill_bench.methods import artifact_settings
    from reskill_bench.trial import TrialConfig, resolve, resolve_artifacts

    config = TrialConfig(task=task, method="reskill", settings=m.trial_settings(),
                         artifacts=artifact_settings("default", skill_epochs=m.epochs, dataset_episodes=m.episodes))
    specs = resolve(config).artifacts()
    paths = resolve_artifacts({"dataset": dataclasses.replace(specs["dataset"], record_only=False),
                               "skill_model": specs["skill_model"]})
    return Path(paths["skill_model"]), Path(paths["dataset"])


@torch.no_grad()
def latent_figures(model, dataset: Path, windows: int = LATENT_WINDOWS, seed: int = SEED) -> dict:
    """Spread of the posterior means of held-out windows (the model's own validation split of ``dataset``),
    and where N(0, I) draws and prior draws fall relative to them."""
    from reskill_bench.data import load_dataset, windows_from_dataset
    from reskill_bench.reskill.meaningful import latent_spread, outside_fraction

    _, val = windows_from_dataset(load_dataset(dataset), horizon=model.horizon,
                                  val_fraction=model.config.val_fraction, seed=model.config.seed)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(val), size=min(windows, len(val)), replace=False)
    states = torch.as_tensor(val.states[pick], dtype=torch.float32)
    actions = torch.as_tensor(val.actions[pick], dtype=torch.float32)
    mu, log_std = model.encode(states, actions)
    gen = torch.Generator().manual_seed(seed)
    iso = torch.randn(len(pick), model.z_dim, generator=gen)
    prior = model.sample_prior(states[:, 0], generator=gen)
    return {"windows": len(pick), **latent_spread(mu.numpy(), log_std.numpy()),
            "outside_isotropic": outside_fraction(iso.numpy(), mu.numpy()),
            "outside_prior": outside_fraction(prior.numpy(), mu.numpy())}


def measure(m: StudyModel) -> dict:
    """Train (if needed) and measure one model: its row."""
    from reskill_bench.commands.skills_eval import evaluate_skills
    from reskill_bench.reskill.build import MODEL_FILE
    from reskill_bench.reskill.fidelity import measure_fidelity
    from reskill_bench.reskill.model import load_skill_model

    start = time.time()
    path, dataset = built(m)
    torch.set_num_threads(1)  # measuring decodes one state at a time: more threads only cost
    model = load_skill_model(path / MODEL_FILE)
    with open(path / "metrics.csv") as fh:
        epochs = list(csv.DictReader(fh))
    train_windows = int(model.meta["train_windows"])
    skills = evaluate_skills(str(path / MODEL_FILE), MEANINGFUL_TASK, samples=SAMPLES, seed=SEED, progress=False,
                             fidelity_episodes=0)
    fid = measure_fidelity(model, FIDELITY_TASK, episodes=FIDELITY_EPISODES, seed=SEED)
    commit, dirty = git_state(Path(__file__).resolve().parents[1])
    return {
        "format": FORMAT, "version": 1, "model": asdict(m), "skill_model": path.name,
        "dataset": dataset.parent.name,
        "training": {"epochs": len(epochs), "train_windows": train_windows,
                     "gradient_steps": len(epochs) * -(-train_windows // model.config.batch_size),
                     "wall_s": round(float(model.meta["train_wall_s"]), 1),
                     "val_recon": float(epochs[-1]["val_recon"]), "val_kl": float(epochs[-1]["val_kl"])},
        "latent": latent_figures(model, dataset),
        "meaningful": {"task": MEANINGFUL_TASK, "samples": skills["samples"],
                       "skills_per_episode": skills["skills_per_episode"], "threshold_m": skills["threshold_m"],
                       "prior": skills["prior"], "isotropic": skills["isotropic"]},
        "fidelity": {"task": FIDELITY_TASK, "episodes": fid["episodes"], "oracle": fid["oracle_success"],
                     "demonstrator": fid["demonstrator_success"], "ratio": fid["ratio"],
                     "ratio_ci": fid["ratio_ci"]},
        "measure_wall_s": round(time.time() - start, 1),
        "command": shlex.join(["python", *sys.argv]), "git_commit": commit, "git_dirty": dirty,
    }


# ----------------------------------------------------------------------------------------------------
# The table and the plot, from the rows alone
# ----------------------------------------------------------------------------------------------------
COLUMNS = ["label", "beta", "kl", "epochs", "episodes", "gradient_steps", "mean_std", "mean_norm",
           "posterior_std", "outside_isotropic", "outside_prior", "meaningful_prior", "prior_ci",
           "meaningful_isotropic", "isotropic_ci", "oracle", "fidelity_ratio"]


def read_rows(out: Path) -> list[dict]:
    rows = [json.loads(p.read_text()) for p in sorted((out / "models").glob("*.json"))]
    order = {m.label: i for i, m in enumerate(GRID)}
    return sorted(rows, key=lambda r: (order.get(r["model"]["label"], len(order)), r["model"]["label"]))


def table_rows(rows: list[dict]) -> list[dict]:
    """One flat record per model, in :data:`COLUMNS` order."""
    out = []
    for r in rows:
        m, lat, mf, fid = r["model"], r["latent"], r["meaningful"], r["fidelity"]
        out.append({"label": m["label"], "beta": f"{m['beta']:g}", "kl": m["kl_reduction"], "epochs": m["epochs"],
                    "episodes": m["episodes"], "gradient_steps": r["training"]["gradient_steps"],
                    "mean_std": f"{lat['mean_std']:.2f}", "mean_norm": f"{lat['mean_norm']:.2f}",
                    "posterior_std": f"{lat['posterior_std']:.3f}",
                    "outside_isotropic": f"{lat['outside_isotropic']:.2f}",
                    "outside_prior": f"{lat['outside_prior']:.2f}",
                    "meaningful_prior": f"{mf['prior']['meaningful']:.2f}",
                    "prior_ci": f"[{mf['prior']['ci_low']:.2f}, {mf['prior']['ci_high']:.2f}]",
                    "meaningful_isotropic": f"{mf['isotropic']['meaningful']:.2f}",
                    "isotropic_ci": f"[{mf['isotropic']['ci_low']:.2f}, {mf['isotropic']['ci_high']:.2f}]",
                    "oracle": f"{fid['oracle']:.2f}", "fidelity_ratio": f"{fid['ratio']:.2f}"})
    return out


def write_report(out: Path, plots: bool = True) -> list[Path]:
    rows = read_rows(out)
    if not rows:
        raise SystemExit(f"no rows under {out / 'models'}: nothing to report")
    flat = table_rows(rows)
    written = [out / "table.md", out / "table.csv"]
    atomic_write_text(written[0], markdown(COLUMNS, [[str(f[c]) for c in COLUMNS] for f in flat]))
    atomic_write_csv(written[1], flat, COLUMNS)
    if plots:
        written.append(plot(rows, out / "meaningful_vs_spread.png"))
    return written


def plot(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for ax, key, xlabel in ((axes[0], "mean_std", "posterior means: std per dimension"),
                            (axes[1], "outside_isotropic", "N(0, I) draws outside the demonstrated skills")):
        x = np.array([r["latent"][key] for r in rows])
        for source, colour in (("prior", "tab:blue"), ("isotropic", "tab:orange")):
            y = np.array([r["meaningful"][source]["meaningful"] for r in rows])
            lo = y - np.array([r["meaningful"][source]["ci_low"] for r in rows])
            hi = np.array([r["meaningful"][source]["ci_high"] for r in rows]) - y
            ax.errorbar(x, y, yerr=[lo, hi], fmt="o", color=colour, capsize=2, label=source)
        for r, xi in zip(rows, x):
            ax.annotate(r["model"]["label"], (xi, r["meaningful"]["prior"]["meaningful"]), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0].set_xscale("log")
    axes[0].set_ylim(0.0, 1.0)
    axes[0].set_ylabel(f"meaningful skills ({MEANINGFUL_TASK})")
    axes[0].legend(frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--only", nargs="+", metavar="LABEL", help="measure only these models of the grid")
    ap.add_argument("--report", action="store_true", help="write the table and plot from the rows; train nothing")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--threads", type=int, default=1, metavar="N",
                    help="torch threads while a model trains (default 1, one core; measuring always uses one)")
    args = ap.parse_args(argv)
    labels = [m.label for m in GRID]
    unknown = sorted(set(args.only or ()) - set(labels))
    if unknown:
        print(f"error: unknown model label(s) {', '.join(unknown)} (the grid: {', '.join(labels)})", file=sys.stderr)
        return 2
    if args.threads < 1:
        print(f"error: --threads must be at least 1, not {args.threads}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    if not args.report:
        for m in GRID:
            target = args.out / "models" / f"{m.label}.json"
            if (args.only and m.label not in args.only) or target.exists():
                continue
            print(f"{m.label}: training and measuring ...", flush=True)
            row = measure(m)
            atomic_write_json(target, row)
            mf = row["meaningful"]
            print(f"{m.label}: spread {row['latent']['mean_std']:.2f}, meaningful prior "
                  f"{mf['prior']['meaningful']:.2f} / isotropic {mf['isotropic']['meaningful']:.2f}, "
                  f"oracle {row['fidelity']['oracle']:.2f}", flush=True)
    for p in write_report(args.out, plots=not args.no_plots):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
