"""The claims' roles come from the spec's ``claims:`` section, not from row names: the synthetic sweep of
test_report under other labels (and other base methods) gives the same claims once its section names the
rows; a section naming a row the spec lacks is one line and exit 2, from ``sweep --dry-run`` and ``report``."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from test_report import TASKS, make_sweep

from reskill_bench.analysis.roles import DEFAULT_ROLES, Roles, default_roles, merge_roles, parse_roles
from reskill_bench.cli import main

ARGS = ["--no-plots", "--reps", "50"]
#: the synthetic sweep's rows -> (label, base method) in the renamed copies
RENAMED = {"plain bases": {"reskill": ("mine", "reskill"), "reskill-no-residual": ("mine-nr", "reskill-no-residual"),
                           "spirl": ("base", "spirl")},
           "opaque bases": {"reskill": ("mine", "my-plugin"), "reskill-no-residual": ("mine-nr", "my-plugin-nr"),
                            "spirl": ("base", "their-baseline")}}
CLAIMS = "claims: {flagship: mine, reference: base, ablations: {residual: mine-nr}}\n"


def _renamed(src: Path, root: Path, rows: dict[str, tuple[str, str]], claims: str = CLAIMS) -> Path:
    """A copy of the synthetic sweep with its rows relabelled (and run under other base methods), the spec's
    rows in another order, and ``claims`` appended to its sweep.yaml."""
    root.mkdir(parents=True)
    for task in TASKS:
        for old, (label, base) in rows.items():
            shutil.copytree(src / "runs" / task / old, root / "runs" / task / label)
            for config in (root / "runs" / task / label).glob("seed-*/config.json"):
                config.write_text(json.dumps({**json.loads(config.read_text()), "method": base}))
    methods = "".join(f"  {label}: {{method: {base}}}\n" for label, base in reversed(rows.values()))
    (root / "sweep.yaml").write_text(f"name: synth\ntasks: [{', '.join(TASKS)}]\nmethods:\n{methods}seeds: 4\n"
                                     f"budget: {{env_steps: 1000, eval_every: 250, eval_episodes: 4}}\n{claims}")
    return root


@pytest.fixture(scope="module")
def default_report(tmp_path_factory) -> tuple[Path, Path]:
    sweep = make_sweep(tmp_path_factory.mktemp("default") / "synth")
    out = tmp_path_factory.mktemp("default-out")
    assert main(["report", str(sweep), "--out", str(out), *ARGS]) == 0
    return sweep, out


def _claims(out: Path, rename: dict[str, str] | None = None) -> list[str]:
    text = (out / "tables" / "claims.md").read_text()
    for old, new in (rename or {}).items():
        text = text.replace(f"`{new}`", f"`{old}`").replace(f"> {new})", f"> {old})")
    return text.splitlines()


def _main_csv(out: Path) -> dict[tuple[str, str], dict[str, str]]:
    with open(out / "tables" / "main.csv") as f:
        return {(r["task"], r["method"]): r for r in csv.DictReader(f)}


@pytest.mark.parametrize("kind", RENAMED)
def test_named_roles_under_other_labels_give_the_same_claims(default_report, tmp_path, kind):
    sweep, default_out = default_report
    rows = RENAMED[kind]
    mine = _renamed(sweep, tmp_path / "mine", rows)
    out = tmp_path / "out"
    assert main(["report", str(mine), "--out", str(out), *ARGS]) == 0
    rename = {old: label for old, (label, _) in rows.items()}
    assert _claims(out, rename) == _claims(default_out)
    assert any("P(ReSkill > mine-nr)" in line for line in _claims(out))
    # the reference role is the ratio columns' default reference too, and every number is the same
    own, theirs = _main_csv(default_out), _main_csv(out)
    for (task, label), row in own.items():
        other = theirs[(task, rename[label])]
        assert {**other, "method": label, "reference": row["reference"]} == row
        assert other["reference"] == "base"
    ablation = (out / "tables" / "ablation.md").read_text()
    assert "| ReSkill (full) (`mine`) |" in ablation and "| w/o residual policy (`mine-nr`) |" in ablation
    assert "base" not in ablation.split("\n| --- ")[1]


def test_without_the_section_opaque_bases_have_no_roles(default_report, tmp_path):
    sweep, _ = default_report
    mine = _renamed(sweep, tmp_path / "mine", RENAMED["opaque bases"], claims="")
    out = tmp_path / "out"
    assert main(["report", str(mine), "--out", str(out), *ARGS]) == 0
    assert not (out / "tables" / "claims.md").exists() and not (out / "tables" / "ablation.md").exists()
    assert {r["reference"] for r in _main_csv(out).values()} == {"base"}  # no reference role: the first row


def test_a_section_names_exactly_its_roles(default_report, tmp_path):
    sweep, _ = default_report
    rows = RENAMED["plain bases"]
    mine = _renamed(sweep, tmp_path / "mine", rows, claims="claims: {flagship: mine, reference: base}\n")
    out = tmp_path / "out"
    assert main(["report", str(mine), "--out", str(out), *ARGS]) == 0
    text = (out / "tables" / "claims.md").read_text()
    assert "sooner than SPiRL" in text and "residual policy" not in text  # mine-nr has no role, though by base


def test_default_roles_are_one_table_by_base_method():
    methods = {"a": "spirl", "reskill": "reskill", "b": "reskill", "c": "reskill-no-prior", "d": "ppo"}
    assert default_roles(methods) == Roles(flagship="reskill", reference="a", prior="c")
    assert default_roles({"x": "reskill", "y": "reskill"}).flagship == "x"  # no row under the name: the first
    assert default_roles({"reskill": "ppo"}) == Roles()  # a label is not a base method
    assert set(DEFAULT_ROLES) == {"flagship", "reference", "residual", "prior"}
    assert parse_roles({"ablations": {"prior": "d"}, "reference": None}, methods) == Roles(prior="d")


def test_merged_roles_come_from_the_first_directory_that_fills_each():
    first, second = Roles(flagship="mine@a", residual=None), Roles(flagship="reskill", reference="spirl")
    assert merge_roles([first, second]) == Roles(flagship="mine@a", reference="spirl")
    assert Roles(flagship="x", prior="y").relabel({"x": "x@s"}) == Roles(flagship="x@s", prior="y")


def test_merged_report_takes_roles_from_the_directory_that_has_them(default_report, tmp_path):
    sweep, default_out = default_report
    plugin = tmp_path / "plugin"
    (plugin / "runs" / TASKS[0]).mkdir(parents=True)
    shutil.copytree(sweep / "runs" / TASKS[0] / "spirl", plugin / "runs" / TASKS[0] / "other")
    (plugin / "sweep.yaml").write_text(f"name: plugin\ntasks: [{TASKS[0]}]\nmethods:\n  other: {{method: spirl}}\n"
                                       "seeds: 4\nbudget: {env_steps: 1000, eval_every: 250, eval_episodes: 4}\n"
                                       "claims: {}\n")  # no roles: the synthetic sweep's fill them
    out = tmp_path / "out"
    assert main(["report", str(plugin), str(sweep), "--out", str(out), *ARGS]) == 0
    assert "P(ReSkill > reskill-no-residual)" in (out / "tables" / "claims.md").read_text()
    assert {r["reference"] for r in _main_csv(out).values()} == {"spirl"}


def _one_line(capsys, *needles: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err


BAD = {"unknown row": ("claims: {flagship: mien}\n", "claims: flagship 'mien' is not a row of methods; did you mean"),
       "unknown ablation row": ("claims: {ablations: {prior: nope}}\n", "ablations.prior 'nope' is not a row"),
       "two roles": ("claims: {flagship: mine, reference: mine}\n", "a row takes one role at most"),
       "unknown key": ("claims: {flagshp: mine}\n", "unknown key 'claims.flagshp'; did you mean 'flagship'?")}


@pytest.mark.parametrize("case", BAD)
def test_bad_claims_section_refused_by_the_report(default_report, tmp_path, capsys, case):
    sweep, _ = default_report
    claims, message = BAD[case]
    mine = _renamed(sweep, tmp_path / "mine", RENAMED["plain bases"], claims=claims)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["report", str(mine), "--out", str(out), *ARGS]) == 2
    _one_line(capsys, f"{mine / 'sweep.yaml'}: ", message)
    assert not out.exists()


@pytest.mark.parametrize("case", BAD)
def test_bad_claims_section_refused_by_sweep_dry_run(tmp_path, capsys, case):
    claims, message = BAD[case]
    smoke = Path(__file__).resolve().parents[1] / "sweeps" / "smoke.yaml"
    spec = tmp_path / "spec.yaml"
    text = smoke.read_text().replace("  reskill: {", "  mine: {method: reskill, ")
    spec.write_text(text + claims)
    capsys.readouterr()
    assert main(["sweep", str(spec), "--dry-run", "--out", str(tmp_path / "r")]) == 2
    _one_line(capsys, f"{spec}: ", message)
    assert not (tmp_path / "r").exists()


def test_a_good_claims_section_passes_the_dry_run(tmp_path, capsys):
    smoke = Path(__file__).resolve().parents[1] / "sweeps" / "smoke.yaml"
    spec = tmp_path / "spec.yaml"
    text = smoke.read_text().replace("  reskill: {", "  mine: {method: reskill, ")
    spec.write_text(text + "claims: {flagship: mine, ablations: {residual: reskill-no-residual}}\n")
    assert main(["sweep", str(spec), "--dry-run", "--out", str(tmp_path / "r")]) == 0
