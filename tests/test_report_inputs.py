"""The report on damaged runs and bad input: damaged runs are listed apart from missing ones, naming the file
(exit 0, counted on stderr); bad arguments are one line, exit 2, checked before any work, nothing left."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pytest
from test_report import TASKS, _table, make_sweep

from reskill_bench.analysis import outputs
from reskill_bench.cli import main

FAST_ARGS = ["--no-plots", "--reps", "20"]
REL = f"runs/{TASKS[0]}/spirl/seed-1"


@pytest.fixture
def sweep(tmp_path) -> Path:
    return make_sweep(tmp_path / "synth")


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _cut_metrics(run: Path) -> None:
    lines = (run / "metrics.csv").read_text().splitlines()
    (run / "metrics.csv").write_text("\n".join(lines[:3]) + "\n")  # 2 of 5 evaluations


def _bump_config(run: Path) -> None:
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "eval_episodes": 10}))


DAMAGE = {
    "cut metrics": (_cut_metrics, "metrics.csv: 2 evaluation rows, summary.json says 5"),
    "garbage summary": (lambda d: (d / "summary.json").write_bytes(b"\x00\xffnot json"),
                        "summary.json: not valid JSON"),
    "summary list": (lambda d: (d / "summary.json").write_text("[1, 2]"), "summary.json: not a JSON object"),
    "garbage config": (lambda d: (d / "config.json").write_text("{oops"), "config.json: not valid JSON"),
    "no config": (lambda d: (d / "config.json").unlink(), "config.json: missing"),
    "config of another spec": (_bump_config, "config.json: eval_episodes 10, the spec says 4"),
    "no metrics": (lambda d: (d / "metrics.csv").unlink(), "metrics.csv: missing for a run marked complete"),
    "wrong final": (lambda d: (d / "summary.json").write_text(json.dumps(
        {"status": "complete", "final_success_rate": 0.25, "env_steps": 1000, "evaluations": 5})),
        "metrics.csv: last success rate 1, summary.json says 0.25"),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_damaged_run_listed_apart_from_missing(sweep, tmp_path, capsys, case):
    damage, reason = DAMAGE[case]
    damage(sweep / REL)
    out = tmp_path / "out"
    assert main(["report", str(sweep), "--out", str(out), *FAST_ARGS]) == 0
    cap = capsys.readouterr()
    assert f"damaged: {REL}: {reason}" in cap.out
    assert "22 complete" not in cap.out and "21 complete, 1 failed, 1 damaged, 1 missing" in cap.out
    assert cap.err == ("reskill-bench report: warning: 1 of 24 runs damaged (listed above and in tables/runs.md; "
                       "left out of the statistics)\n")
    runs_md = (out / "tables" / "runs.md").read_text()
    assert "1 failed, 1 damaged, 1 missing" in runs_md
    damaged_part = runs_md.split("Damaged (the file, and what is wrong with it):")[1].split("Missing:")[0]
    assert f"- `{REL}`: {reason}" in damaged_part
    assert _table(out)[(TASKS[0], "spirl")]["runs"] == "3"  # left out of the numbers


def test_run_without_summary_is_missing_not_damaged(sweep, tmp_path, capsys):
    (sweep / REL / "summary.json").unlink()  # still running, or killed before it finished
    assert main(["report", str(sweep), "--out", str(tmp_path / "o"), *FAST_ARGS]) == 0
    cap = capsys.readouterr()
    assert f"missing: {REL}: no summary.json" in cap.out and cap.err == ""


def test_strict_refuses_damaged_runs_writing_nothing(sweep, tmp_path, capsys):
    _cut_metrics(sweep / REL)
    out = tmp_path / "out"
    assert main(["report", str(sweep), "--out", str(out), "--strict", *FAST_ARGS]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{sweep / REL}: damaged run: metrics.csv: 2 evaluation" in err
    assert not out.exists()


def _one_line(capsys, *needles: str) -> str:
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


@pytest.mark.parametrize("case", ["out is a file", "out under a file", "out unwritable", "no sweep dir",
                                  "sweep dir is a file", "reps 0", "several dirs without out"])
def test_bad_arguments_are_one_line_before_any_work(sweep, tmp_path, capsys, monkeypatch, case):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    before = _files(tmp_path)
    args = {"out is a file": [str(sweep), "--out", str(a_file)],
            "out under a file": [str(sweep), "--out", str(a_file / "sub")],
            "out unwritable": [str(sweep), "--out", str(tmp_path / "ro" / "out")],
            "no sweep dir": [str(tmp_path / "nope"), "--out", str(tmp_path / "o")],
            "sweep dir is a file": [str(a_file), "--out", str(tmp_path / "o")],
            "reps 0": [str(sweep), "--out", str(tmp_path / "o"), "--reps", "0"],
            "several dirs without out": [str(sweep), str(sweep)]}[case]
    needle = {"out is a file": "exists and is not a directory", "out under a file": "is a file, not a directory",
              "out unwritable": "is not writable", "no sweep dir": "no such results directory",
              "sweep dir is a file": "not a directory", "reps 0": "--reps must be in [1, ",
              "several dirs without out": "--out is required"}[case]
    if case == "out unwritable":
        (tmp_path / "ro").mkdir()
        before = _files(tmp_path)
        real = outputs.os.access  # the tests run as root, for whom a read-only mode does not stop writes
        monkeypatch.setattr(outputs.os, "access",
                            lambda p, mode: False if Path(p).name == "ro" else real(p, mode))
    # the run loader must not be reached: the inputs are checked before any work
    monkeypatch.setattr("reskill_bench.analysis.report.load_merged",
                        lambda *a: pytest.fail("loaded runs before checking the arguments"))
    assert main(["report", *FAST_ARGS, *args]) == 2
    _one_line(capsys, needle)
    assert _files(tmp_path) == before and not (tmp_path / "o").exists()


def test_write_failure_leaves_nothing_partial(sweep, tmp_path, capsys, monkeypatch):
    """A full disk mid-way: one line, exit 2; a new --out is not left behind, an old report is untouched."""
    real = outputs._write_file
    calls = []

    def flaky(path, data):
        calls.append(path)
        if len(calls) == 4:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, data)

    monkeypatch.setattr(outputs, "_write_file", flaky)
    out = tmp_path / "new" / "report"
    assert main(["report", str(sweep), "--out", str(out), *FAST_ARGS]) == 2
    _one_line(capsys, "No space left on device", "nothing was written")
    assert not (tmp_path / "new").exists()
    # an earlier report in --out stays exactly as it was
    monkeypatch.setattr(outputs, "_write_file", real)
    old = tmp_path / "old"
    assert main(["report", str(sweep), "--out", str(old), *FAST_ARGS]) == 0
    capsys.readouterr()
    (sweep / "sweep.yaml").write_text((sweep / "sweep.yaml").read_text().replace("name: synth", "name: other"))
    before = _files(old)
    calls.clear()
    monkeypatch.setattr(outputs, "_write_file", flaky)
    assert main(["report", str(sweep), "--out", str(old), *FAST_ARGS]) == 2
    _one_line(capsys, "No space left on device")
    assert _files(old) == before  # no staging directory, no half-replaced tables


@pytest.mark.parametrize("spec, needle", [
    (b"\xff\xfe\x00b\x00i\x00n", "not a UTF-8 text file"),
    (b"name: x\ntasks: [a]\nmethods: {m: {}}\nseeds: 99999999999999\nbudget: {env_steps: 10, eval_every: 5}\n",
     "seeds: must be an integer in [1, 100000]"),
    (b"name: x\ntasks: [a]\nmethods: {../m: {}}\nseeds: 1\nbudget: {env_steps: 10, eval_every: 5}\n",
     "not a usable directory name"),
    (b"name: x\ntasks: [a]\nmethods: {m: {}}\nseeds: 1\nbudget: {env_steps: true, eval_every: 5}\n",
     "budget.env_steps: must be an integer"),
    (b"name: x\ntasks: [a]\nmethods: {m: {}}\nseeds: 1\nbudget: {env_steps: 100000000000, eval_every: 1}\n",
     "above 100000 evaluations"),
])
def test_malformed_sweep_yaml_is_one_line(tmp_path, capsys, spec, needle):
    d = tmp_path / "s"
    d.mkdir()
    (d / "sweep.yaml").write_bytes(spec)
    assert main(["report", str(d), "--out", str(tmp_path / "o"), *FAST_ARGS]) == 2
    _one_line(capsys, needle)
    assert not (tmp_path / "o").exists()
