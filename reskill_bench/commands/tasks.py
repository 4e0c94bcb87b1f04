"""``reskill-bench tasks``: the registered tasks."""

from __future__ import annotations

import argparse
import json

from reskill_bench.tasks import list_tasks

EXAMPLES = """examples:
  reskill-bench tasks
  reskill-bench tasks --role downstream
  reskill-bench tasks --json

A task with shift axes (column shifts) also takes variants that set a level on them, wherever a task name
is accepted: fetch-slippery-push@sliding_friction=0.1 (docs/tasks.md).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("tasks", help="list the registered tasks", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.add_argument("--role", choices=["demonstration", "downstream", "control", "reference"],
                   help="only tasks of this role")
    p.add_argument("--suite", help="only tasks of this suite")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.suite is not None:
        suites = sorted({t.suite for t in list_tasks()})
        if args.suite not in suites:
            from reskill_bench.errors import unknown_name

            raise unknown_name("suite", args.suite, suites)
    tasks = list_tasks(role=args.role, suite=args.suite)
    if args.json:
        print(json.dumps([t.as_dict() for t in tasks], indent=2))
        return 0
    cols = ("name", "suite", "role", "skills_from", "obs_dim", "action_dim", "horizon", "gym_id", "shifts")
    rows = [[str(t.as_dict()[c] if t.as_dict()[c] is not None else "-") for c in cols[:-1]]
            + [",".join(t.shifts) or "-"] for t in tasks]
    widths = [max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths)))
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths)))
    return 0
