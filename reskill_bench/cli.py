"""The ``reskill-bench`` command line.

Each verb lives in its own module under :mod:`reskill_bench.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit status. A :class:`~reskill_bench.errors.UserError` raised anywhere below
becomes one line on stderr and exit status 2; so do a malformed command line (argparse's error, without
its usage block), a failed file operation (``OSError``: the path, the reason and the errno name, e.g. a full
disk) and running out of memory. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from reskill_bench import __version__
from reskill_bench.errors import UserError, os_error_line

# Order here is the order `--help` lists the verbs in.
COMMANDS = ["tasks", "methods", "collect", "export_minari", "train_skills", "skills_eval", "run", "sweep", "report",
            "render", "bench", "artifacts"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (no usage block), exit status 2.

    Sub-parsers inherit the class (``add_subparsers`` makes parsers of the parent's type)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        text = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {text} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="reskill-bench",
        description="Benchmark and ablation harness for skill-based RL in robot manipulation.",
        epilog="Run `reskill-bench VERB --help` for a verb's options and examples.",
    )
    parser.add_argument("--version", action="version", version=f"reskill-bench {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="VERB")
    for name in COMMANDS:
        importlib.import_module(f"reskill_bench.commands.{name}").register(subparsers)
    return parser


def _quiet_writer_threads() -> None:
    """A TensorBoard writer's background thread that fails to write (a full disk) would print its own
    traceback; the writer raises the same error in the main thread at its next call, which reports it as
    one line, so the thread's copy is not printed."""
    import threading

    default = threading.excepthook

    def hook(args: threading.ExceptHookArgs) -> None:
        if issubclass(args.exc_type, OSError) and type(args.thread).__module__.startswith("tensorboard"):
            return
        default(args)

    threading.excepthook = hook


def _keep_caches_in_ours() -> None:
    """Nothing is written outside --out, the cache and TMPDIR: other libraries' caches go under the harness's
    cache root unless the user placed them. Torch's compiler cache (``torchinductor_<user>``, made in $TMPDIR
    as soon as an optimizer is built), and matplotlib's config and font cache (``~/.config/matplotlib``,
    ``~/.cache/matplotlib``, made at its import by ``report`` and ``skills-eval --filmstrip``): set here,
    before either is imported. (The GL drivers' shader caches are placed by
    :func:`reskill_bench.render.ensure_gl`, which every rendering path calls.)"""
    import os

    from reskill_bench.store import default_root

    root = default_root().absolute()
    for var, sub in (("TORCHINDUCTOR_CACHE_DIR", "torchinductor"), ("MPLCONFIGDIR", "matplotlib")):
        if not os.environ.get(var):  # matplotlib takes an empty MPLCONFIGDIR for none
            os.environ[var] = str(root / sub)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a malformed command line (already printed)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if not getattr(args, "func", None):
        parser.print_help()
        print(f"reskill-bench: error: no verb given (one of: {', '.join(c.replace('_', '-') for c in COMMANDS)})",
              file=sys.stderr)
        return 2
    prog = f"reskill-bench {args.command}"
    try:
        _keep_caches_in_ours()
        _quiet_writer_threads()
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"{prog}: error: {_one_line(exc) or type(exc).__name__}", file=sys.stderr)
    except OSError as exc:  # a full disk, a read-only directory, a file that vanished: the user's to fix
        print(f"{prog}: error: {_one_line(os_error_line(exc))}", file=sys.stderr)
    except MemoryError:
        print(f"{prog}: error: out of memory (a size or count setting is too large for this machine)",
              file=sys.stderr)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
