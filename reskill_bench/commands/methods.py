"""``reskill-bench methods``: the registered methods, built-in and plugins."""

from __future__ import annotations

import argparse
import json

from reskill_bench.errors import UserError
from reskill_bench.methods import registered_methods

EXAMPLES = """examples:
  reskill-bench methods
  reskill-bench methods --json
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("methods", help="list the registered methods", epilog=EXAMPLES,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print machine-readable JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rows = []
    for name, entry in sorted(registered_methods().items()):
        try:
            cls = entry.load()
            rows.append({"name": name, "source": entry.source, "target": entry.target,
                         "requires": list(cls.requires), "presets": sorted(cls.presets),
                         "evaluation_only": cls.evaluation_only, "description": cls.description})
        except UserError as exc:
            rows.append({"name": name, "source": entry.source, "target": entry.target, "error": str(exc)})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        extra = r.get("error") or r["description"]
        req = ", ".join(r.get("requires", [])) or "-"
        print(f"{r['name']:<22} {r['source']:<16} needs: {req:<28} {extra}")
    return 0
