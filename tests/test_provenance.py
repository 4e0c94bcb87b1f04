"""Provenance of a run: a dirty tree's diff is recorded (results/ left out) and the run says so on stderr."""

from __future__ import annotations

import subprocess

import pytest

from reskill_bench.runner import MAX_DIFF_CHARS, git_diff, git_state, warn_if_dirty


@pytest.fixture
def repo(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "metrics.csv").write_text("a\n1\n")
    git("add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "init")
    return tmp_path


def test_clean_tree_has_no_diff(repo):
    commit, dirty = git_state(repo)
    assert commit and dirty is False and git_diff(repo) == ""


def test_dirty_code_is_recorded_but_a_sweeps_own_results_are_not(repo):
    (repo / "results" / "metrics.csv").write_text("a\n1\n2\n")  # a resumed sweep's own output
    assert git_state(repo)[1] is False and git_diff(repo) == ""
    (repo / "code.py").write_text("x = 2\n")
    assert git_state(repo)[1] is True
    diff = git_diff(repo)
    assert "-x = 1" in diff and "+x = 2" in diff and "metrics.csv" not in diff


def test_a_huge_diff_is_cut_and_says_so(repo):
    (repo / "code.py").write_text("y = 0\n" * (MAX_DIFF_CHARS // 3))
    diff = git_diff(repo)
    assert len(diff) < MAX_DIFF_CHARS + 100 and "[... cut: the diff is" in diff


def test_dirty_run_warns_in_one_line(capsys):
    assert warn_if_dirty("runs/x", {"git_commit": "0123456789abcdef", "git_dirty": True})
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "uncommitted changes" in err[0] and "0123456789" in err[0]
    assert not warn_if_dirty("runs/x", {"git_commit": "0123456789abcdef", "git_dirty": False})
    assert capsys.readouterr().err == ""
