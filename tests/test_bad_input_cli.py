"""More malformed command lines (tests/bad_input_cases.py: the ones tests/test_bad_input.py does not hold),
each ending the way a bad input must: exit status 2, one line on stderr, no traceback, nothing created in
TMPDIR or changed outside the scratch directory.

Every case runs twice: in this process (``main(argv)``, under a minute for all of them, in the default run),
and as its own ``reskill-bench`` process on a fresh scratch directory, which also catches what the in-process
call cannot: a warning printed at import time, a write to TMPDIR by an import, the exit status the shell
sees. The process part is marked ``slow`` and left out of the default run (pyproject's ``addopts``): about
8-10 s a case on 2 cores under a load of 7-8, most of it the imports of torch and the task suites, so over
half an hour for all of them, one at a time. To run it::

    .venv/bin/python -m pytest -m slow tests/test_bad_input_cli.py
    .venv/bin/python -m pytest -m slow tests/test_bad_input_cli.py -k seed     # cases whose id has "seed"
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from bad_input_cases import CASES

from reskill_bench.cli import main

#: a case must end within this; a validation that let training start would run for minutes
TIMEOUT_S = 120
BOOT = "import sys\nfrom reskill_bench.cli import main\nsys.exit(main(sys.argv[1:]))\n"
PARAMS = [pytest.param(c, id=c["id"]) for c in CASES]


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory) -> Path:
    """A 3-episode dataset and an untrained skill model that fits fetch-slippery-push (built once)."""
    from reskill_bench.data.collect import collect_dataset
    from reskill_bench.reskill.model import SkillModel, save_skill_model
    from reskill_bench.reskill.skill_config import get_config

    fix = tmp_path_factory.mktemp("fixtures")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RESKILL_BENCH_CACHE", str(fix / "cache"))
        collect_dataset("fetch-place-multigoal", 3, seed=0, workers=1, out=fix / "data.hdf5", progress=False)
    save_skill_model(SkillModel(get_config("paper"), 28, 4), fix / "model.pt")
    return fix


def snapshot(d: Path) -> dict[str, tuple]:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*")}


def _checkpoint_file(scratch: Path, cache: Path) -> Path:
    """Where ``run`` (the cases' RUN command line) looks for its checkpoint, computed by the harness itself."""
    from reskill_bench.runner import TrialConfig, checkpoint_path, resolve_config

    trial = TrialConfig(task="fetch-slippery-push", method="ppo", seed=0, env_steps=512, eval_every=512 // 10)
    return checkpoint_path(resolve_config(trial)[3], scratch / "r", cache)


class Case:
    """One case's directories (``scratch/``, a ``tmp/`` that must stay empty, an ``outside/`` that must stay
    as it is), filled as the case says; ``env`` holds the variables the call must see."""

    def __init__(self, case: dict, base: Path, fix: Path):
        self.scratch, self.tmp, self.outside = base / "scratch", base / "tmp", base / "outside"
        for d in (self.scratch, self.tmp, self.outside):
            d.mkdir(parents=True)
        (self.outside / "keep.txt").write_text("keep\n")
        self.argv = [a.replace("{FIX}", str(fix)) for a in case["argv"]]
        self.env = {"HOME": str(self.scratch), "XDG_CACHE_HOME": str(self.scratch / ".xdg-cache"),
                    "RESKILL_BENCH_CACHE": str(self.scratch / "cache"), "TMPDIR": str(self.tmp)}
        self.env.update({k: v.replace("{S}", str(self.scratch)) for k, v in case.get("env", {}).items()})
        for rel, content in case.get("files", {}).items():
            p = self.scratch / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
        for rel in case.get("dirs", ()):
            (self.scratch / rel).mkdir(parents=True, exist_ok=True)
        for rel, obj in case.get("torch", {}).items():
            import torch

            torch.save(obj, self.scratch / rel)
        if "h5" in case:
            import h5py

            with h5py.File(self.scratch / case["h5"], "w") as f:
                f.create_dataset("x", data=[1, 2])
        if "checkpoint" in case:
            ck = _checkpoint_file(self.scratch, Path(self.env["RESKILL_BENCH_CACHE"]))
            ck.parent.mkdir(parents=True, exist_ok=True)
            ck.write_bytes(case["checkpoint"])
        self.holder = None
        if "holder" in case:  # a live process named as the lock's holder
            self.holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
            lock = self.scratch / case["holder"]
            lock.parent.mkdir(parents=True, exist_ok=True)
            lock.write_text(json.dumps({"pid": self.holder.pid, "host": socket.gethostname(), "started": "now"}))
        self.before = snapshot(self.outside)

    def close(self) -> None:
        if self.holder is not None:
            self.holder.kill()
            self.holder.wait()

    def problems(self, code, out: str, err: str) -> list[str]:
        """What is wrong with how the call ended (an empty list: it ended as a bad input must)."""
        lines = [ln for ln in err.splitlines() if ln.strip()]
        found = []
        if code != 2:
            found.append(f"exit {code}")
        if len(lines) != 1:
            found.append(f"{len(lines)} stderr lines")
        elif not (lines[0].startswith("reskill-bench") and "error" in lines[0]):
            found.append("not a reskill-bench error line")
        if "Traceback" in out + err:
            found.append("traceback")
        if any(self.tmp.iterdir()):
            found.append(f"created in TMPDIR: {sorted(p.name for p in self.tmp.iterdir())[:3]}")
        if snapshot(self.outside) != self.before:
            found.append("changed outside the scratch directory")
        return found + ([f"stderr: {err[-1500:]}"] if found else [])


@pytest.fixture
def make_case(tmp_path, fixtures):
    made: list[Case] = []

    def make(case: dict) -> Case:
        made.append(Case(case, tmp_path, fixtures))
        return made[-1]

    yield make
    for c in made:
        c.close()


def test_cases_are_new():
    """No case repeats one of tests/test_bad_input.py's (same command line, same files)."""
    import test_bad_input as first

    def key(c: dict) -> tuple:
        return tuple(c["argv"]), repr(sorted(c.get("files", {}).items())), tuple(c.get("dirs", ()))

    theirs = {key(p.values[0]) for p in first.CASES}
    assert not [c["id"] for c in CASES if key(c) in theirs]
    assert len(CASES) >= 200


@pytest.mark.parametrize("bad", PARAMS)
def test_malformed_input_in_process(bad, make_case, monkeypatch, capsys):
    c = make_case(bad)
    monkeypatch.chdir(c.scratch)
    for k, v in c.env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)  # main() sets it; undone after the test
    monkeypatch.setattr(tempfile, "tempdir", None)
    code = main(c.argv)
    out, err = capsys.readouterr()
    assert not c.problems(code, out, err)


@pytest.mark.slow
@pytest.mark.parametrize("bad", PARAMS)
def test_malformed_input_as_a_process(bad, make_case):
    c = make_case(bad)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "RESKILL_", "XDG_", "TORCHINDUCTOR_"))}
    env.update(c.env, OMP_NUM_THREADS="1")
    try:
        p = subprocess.run([sys.executable, "-c", BOOT, *c.argv], capture_output=True, text=True, errors="replace",
                           env=env, cwd=c.scratch, timeout=TIMEOUT_S)
        code, out, err = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as exc:
        code, out, err = "timeout", str(exc.stdout or ""), str(exc.stderr or "")
    assert not c.problems(code, out, err)
