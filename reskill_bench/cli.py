"""The ``reskill-bench`` command line.

Each verb lives in its own module under :mod:`reskill_bench.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit status. A :class:`~reskill_bench.errors.UserError` raised anywhere below
becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from reskill_bench import __version__
from reskill_bench.errors import UserError

# Order here is the order `--help` lists the verbs in.
COMMANDS = ["tasks", "methods", "collect", "export_minari", "train_skills", "skills_eval", "run", "sweep", "report", "render", "bench"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reskill-bench",
        description="Benchmark and ablation harness for skill-based RL in robot manipulation.",
        epilog="Run `reskill-bench VERB --help` for a verb's options and examples.",
    )
    parser.add_argument("--version", action="version", version=f"reskill-bench {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="VERB")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"reskill_bench.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"reskill_bench.commands.{name}":
                continue  # verb not built yet
            raise
        module.register(subparsers)
    return parser




def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"reskill-bench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"reskill-bench {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
