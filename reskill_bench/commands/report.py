"""``reskill-bench report``: the tables and plots of a sweep (or of several, merged), from their raw runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXAMPLES = """examples:
  reskill-bench report results/smoke                       # tables/ and plots/ inside the results directory
  reskill-bench report results/ablations --reference reskill-no-residual
  reskill-bench report results/ladder/ladder-control --out /tmp/report   # leave the results directory untouched
  reskill-bench report results/ladder/ladder-control my-results/ --out cmp/   # merge: compare against committed runs

Writes tables/main.{md,csv,tex} (per task and over all tasks: final success IQM with stratified-bootstrap
95 % CIs, censored steps to 50 % and 80 % success and their ratio to the reference method, AUC, the
meaningful-skill ratio), tables/ablation.{md,csv,tex} (the ReSkill rows, in the paper's shape),
tables/runs.{md,csv} (every trial: complete, failed, damaged or missing) and plots/*.{png,pdf}. The
bootstrap is seeded: the same runs give byte-identical files. Several directories are merged after checking
they were measured the same way (budget, evaluation, task definition, simulator and harness versions);
a source column says where each row came from. Damaged runs (files that contradict each other or cannot
be read) are listed and left out; stderr says how many (--strict: an error instead). See docs/report.md.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("report", help="tables (md, csv, tex) and plots (png, pdf) from sweeps' runs",
                              epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dirs", type=Path, nargs="+", metavar="DIR",
                   help="a sweep's results directory (holds sweep.yaml and runs/); several are merged")
    p.add_argument("--out", type=Path, default=None,
                   help="where tables/ and plots/ go (default: DIR; required with several directories)")
    p.add_argument("--reference", default=None,
                   help="the method steps-to-threshold ratios are taken against (default: spirl if the sweep "
                        "has it, else the spec's first method)")
    p.add_argument("--reps", type=int, default=None, help="bootstrap replicates (default 2000, at most 100000)")
    p.add_argument("--no-plots", action="store_true", help="tables only")
    p.add_argument("--strict", action="store_true",
                   help="a damaged run is an error (exit 2, nothing written) instead of a listed exclusion")
    p.set_defaults(func=run)


MAX_REPS = 100_000  # 2000 is the default; beyond this the bootstrap's arrays would not fit in memory


def _check_inputs(args: argparse.Namespace) -> tuple[int, Path]:
    """Every argument checked before any work: replicates, directories, the output directory."""
    from reskill_bench.analysis import stats
    from reskill_bench.analysis.outputs import check_out_dir
    from reskill_bench.errors import UserError

    reps = stats.DEFAULT_REPS if args.reps is None else args.reps
    if not 1 <= reps <= MAX_REPS:
        raise UserError(f"--reps must be in [1, {MAX_REPS}], got {reps}")
    for d in args.dirs:
        if not d.is_dir():
            raise UserError(f"{d}: {'not a directory' if d.exists() else 'no such results directory'}")
    if args.out is None and len(args.dirs) > 1:
        raise UserError("--out is required with several results directories (where the merged report goes)")
    out = args.out if args.out is not None else args.dirs[0]
    check_out_dir(out)
    return reps, out


def run(args: argparse.Namespace) -> int:
    from reskill_bench.analysis.report import build_report, status_counts

    reps, out = _check_inputs(args)
    rep, written = build_report(args.dirs, out, args.reference, reps=reps, plots=not args.no_plots,
                                strict=args.strict)
    counts = status_counts(rep)
    name = f"{len(args.dirs)} directories merged, " if rep.merged else ""
    print(f"report {rep.info.name}: {name}{len(rep.runs)} trials: {counts['complete']} complete, "
          f"{counts['failed']} failed, {counts['damaged']} damaged, {counts['missing']} missing; "
          f"reference {rep.reference}")
    for r in rep.runs:
        if r.status != "complete":
            where = f"{r.source}/{r.path.as_posix()}" if rep.merged else r.path.as_posix()
            print(f"  {r.status}: {where}: {r.reason}")
    for p in rep.extra:
        print(f"  not in the spec (not used): {p}")
    print(f"wrote {len(written)} files under {out}: tables/ ({sum(p.parent.name == 'tables' for p in written)}), "
          f"plots/ ({sum(p.parent.name == 'plots' for p in written)})")
    if counts["damaged"]:
        print(f"reskill-bench report: warning: {counts['damaged']} of {len(rep.runs)} runs damaged (listed above "
              f"and in tables/runs.md; left out of the statistics)", file=sys.stderr)
    return 0
