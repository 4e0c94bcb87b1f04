"""``reskill-bench train-skills``: train a skill model on a demonstration dataset, as a cached artifact."""

from __future__ import annotations

import argparse
from pathlib import Path

from reskill_bench.checks import MAX_THREADS, check_output_dir, check_output_file, int_range, nonempty
from reskill_bench.errors import UserError, unknown_name
from reskill_bench.io import atomic_copy
from reskill_bench.methods import check_config_values

EPILOG = """\
examples:
  reskill-bench train-skills ~/.cache/reskill-bench/dataset/<key>
  reskill-bench train-skills data/ --config released
  reskill-bench train-skills data/ --set epochs=20 --set beta=1e-3 --out skills.pt
  reskill-bench train-skills data/ --cache /shared/cache --threads 2

The model is stored under <cache>/skill-model/<key>/ (model.pt, metrics.csv, config.json, tb/), keyed by
the dataset's content hash and the resolved config: running the same command again trains nothing.
Configs: paper (the ReSkill paper's values, default) and released (the released code's values); any
field can be overridden with --set key=value (e.g. z_dim, beta, epochs, lr, flow_lr, decoder_hidden=128,64).
"""

MODELS = ("reskill",)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train-skills", help="train a skill model (beta-VAE + flow prior) on a dataset",
        description="Train a skill model on a demonstration dataset; cached by dataset hash and config.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dataset", metavar="DATASET", type=nonempty, help="a dataset written by `reskill-bench collect`")
    p.add_argument("--model", default="reskill", help="skill model (default reskill)")
    p.add_argument("--config", default="paper", help="named config: paper (default) or released")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field (repeatable)")
    p.add_argument("--out", help="also copy the trained checkpoint to this path")
    p.add_argument("--cache", help="artifact store root (default $RESKILL_BENCH_CACHE, else "
                                    "$XDG_CACHE_HOME/reskill-bench, else ~/.cache/reskill-bench)")
    p.add_argument("--threads", type=int_range(1, MAX_THREADS), help="torch threads (default: torch's own choice)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from reskill_bench.io import read_json
    from reskill_bench.reskill.build import MODEL_FILE, build_skill_model
    from reskill_bench.settings import parse_settings
    from reskill_bench.reskill.skill_config import get_config
    from reskill_bench.store import ArtifactStore, default_root

    if args.model not in MODELS:
        raise unknown_name("skill model", args.model, MODELS)
    keys = [pair.partition("=")[0].strip() for pair in args.overrides]
    twice = next((k for i, k in enumerate(keys) if k in keys[:i]), None)
    if twice is not None:
        raise UserError(f"--set {twice} is given twice")
    config = get_config(args.config, parse_settings(args.overrides))
    check_config_values(f"skill config {config.name}", config)
    dataset = Path(args.dataset).expanduser()
    if not dataset.exists():
        raise UserError(f"dataset {args.dataset!r} does not exist")
    if args.out is not None:
        check_output_file(args.out, "--out")
    check_output_dir(args.cache if args.cache else default_root(), "--cache")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    store = ArtifactStore(args.cache) if args.cache else ArtifactStore()
    path, trained = build_skill_model(dataset, config, model=args.model, store=store,
                                      progress=not args.no_progress)
    manifest = read_json(path / "ARTIFACT.json")
    final = manifest.get("final", {})
    state = "trained" if trained else "already built, reused"
    print(f"skill model ({config.name}, {state}): {path / MODEL_FILE}")
    if final:
        print(f"  epochs {final.get('epoch')}  val recon MSE {final.get('val_recon', float('nan')):.5f}  "
              f"val flow NLL {final.get('val_flow_nll', float('nan')):.3f}  "
              f"{manifest.get('s_per_epoch', float('nan')):.1f} s/epoch")
    if args.out:
        atomic_copy(path / MODEL_FILE, Path(args.out).expanduser())
        print(f"  copied to {args.out}")
    return 0
