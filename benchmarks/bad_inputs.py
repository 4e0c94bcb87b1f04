"""Fire ~250 malformed inputs at the ``reskill-bench`` CLI, each a subprocess on a fresh scratch directory,
and count the ones that do not end the way a bad input must: exit status 2, exactly one non-empty line on
stderr, no traceback, and nothing created or changed outside the scratch directory.

Each case runs with cwd, HOME, XDG_CACHE_HOME and RESKILL_BENCH_CACHE inside its scratch directory and
TMPDIR pointed at a sentinel directory beside it (which must stay empty: SB3 and Ray write their temporary
directories there); a sibling directory ``outside/`` holds a file that must stay as it is (labels such as
``../outside`` aim at it).

    .venv/bin/python benchmarks/bad_inputs.py              # all cases, 2 at a time
    .venv/bin/python benchmarks/bad_inputs.py -k seed -v   # cases whose id contains "seed", with their stderr
    .venv/bin/python benchmarks/bad_inputs.py --root /tmp/base   # another checkout (editable install remapped)

About 5 s a case on a loaded 2-core machine (the import of torch and the task suites dominates).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
PPO = "{n_steps: 256, batch_size: 64, n_epochs: 1, net_arch: [16, 16]}"
BASE = {
    "name": "name: t",
    "tasks": "tasks: [fetch-slippery-push]",
    "methods": f"methods:\n  ppo: {{set: {PPO}}}",
    "seeds": "seeds: 1",
    "budget": "budget: {env_steps: 512, eval_every: 256, eval_episodes: 1}",
}


def spec(**over: str | None) -> str:
    """The valid base spec with some top-level entries replaced (a string is the entry's whole text; None
    drops it)."""
    parts = dict(BASE)
    for k, v in over.items():
        if v is None:
            parts.pop(k, None)
        else:
            parts[k] = v
    return "\n".join(parts.values()) + "\n"


def methods(body: str) -> str:
    return spec(methods=f"methods: {body}")


def budget(body: str) -> str:
    return spec(budget=f"budget: {body}")


def resources(body: str) -> str:
    return spec(resources=f"resources: {body}")


def artifacts(body: str) -> str:
    return spec(artifacts=f"artifacts: {body}")


SWEEP = ["sweep", "s.yaml", "--out", "res", "--quiet"]


def sweep_cases() -> list[dict]:
    specs = {
        "seeds-0": spec(seeds="seeds: 0"),
        "seeds-neg": spec(seeds="seeds: -2"),
        "seeds-empty": spec(seeds="seeds: []"),
        "seeds-list-neg": spec(seeds="seeds: [-1]"),
        "seeds-list-1e29": spec(seeds="seeds: [1e29]"),
        "seeds-huge": spec(seeds="seeds: 99999999999999"),
        "seeds-dup": spec(seeds="seeds: [0, 0]"),
        "seeds-bool": spec(seeds="seeds: true"),
        "seeds-list-bool": spec(seeds="seeds: [true]"),
        "seeds-float": spec(seeds="seeds: 1.5"),
        "seeds-str": spec(seeds="seeds: '3'"),
        "seeds-2p32": spec(seeds="seeds: [4294967296]"),
        "seeds-map": spec(seeds="seeds: {a: 1}"),
        "seeds-null": spec(seeds="seeds: null"),
        "seeds-list-float": spec(seeds="seeds: [1.0e+29]"),
        "tasks-dup": spec(tasks="tasks: [fetch-slippery-push, fetch-slippery-push]"),
        "tasks-empty": spec(tasks="tasks: []"),
        "tasks-str": spec(tasks="tasks: fetch-slippery-push"),
        "tasks-unknown": spec(tasks="tasks: [nosuch]"),
        "tasks-int": spec(tasks="tasks: [123]"),
        "tasks-null": spec(tasks="tasks: null"),
        "tasks-map": spec(tasks="tasks: {a: 1}"),
        "methods-empty": methods("{}"),
        "methods-list": methods("[ppo]"),
        "label-dotdot-slash": methods('{"../outside/x": {method: ppo}}'),
        "label-slash": methods('{"a/b": {method: ppo}}'),
        "label-empty": methods('{"": {method: ppo}}'),
        "label-dotdot": methods('{"..": {method: ppo}}'),
        "label-dot": methods('{".": {method: ppo}}'),
        "label-abs": methods('{"/tmp/x": {method: ppo}}'),
        "label-nul": methods('{"a\\0b": {method: ppo}}'),
        "label-newline": methods('{"a\\nb": {method: ppo}}'),
        "label-hidden": methods('{".hidden": {method: ppo}}'),
        "label-int": methods("{5: {method: ppo}}"),
        "label-long": methods("{" + "x" * 300 + ": {method: ppo}}"),
        "set-n_steps-neg": methods("{ppo: {set: {n_steps: -500}}}"),
        "set-batch-0": methods("{ppo: {set: {batch_size: 0}}}"),
        "set-lr-nan": methods("{ppo: {set: {learning_rate: .nan}}}"),
        "set-lr-inf": methods("{ppo: {set: {learning_rate: .inf}}}"),
        "set-n_steps-bool": methods("{ppo: {set: {n_steps: true}}}"),
        "set-unknown": methods("{ppo: {set: {nope: 1}}}"),
        "set-list": methods("{ppo: {set: [1, 2]}}"),
        "set-arch-neg": methods("{ppo: {set: {net_arch: [-1]}}}"),
        "set-arch-str": methods("{ppo: {set: {net_arch: abc}}}"),
        "set-gamma-2": methods("{ppo: {set: {gamma: 2}}}"),
        "set-n_steps-huge": methods("{ppo: {set: {n_steps: 99999999999999999999}}}"),
        "method-unknown": methods("{ppo: {method: nosuch}}"),
        "method-int": methods("{ppo: 5}"),
        "method-module": methods('{x: {method: "no.such.module:Cls"}}'),
        "method-notclass": methods('{x: {method: "os:path"}}'),
        "method-list": methods("{ppo: [1]}"),
        "method-extra-key": methods("{ppo: {sett: {}}}"),
        "reskill-hl-unknown": methods("{reskill: {set: {hl.nope: 1}}}"),
        "reskill-skills-unknown": methods("{reskill: {set: {skills.nope: 1}}}"),
        "reskill-zdim-0": methods("{reskill: {set: {skills.z_dim: 0}}}"),
        "reskill-hl-epochs-neg": methods("{reskill: {set: {hl.epochs: -1}}}"),
        "reskill-preset": methods("{reskill: {set: {preset: nosuch}}}"),
        "reskill-gate-str": methods("{reskill: {set: {gate_C: abc}}}"),
        "reskill-rollout-0": methods("{reskill: {set: {rollout_steps: 0}}}"),
        "reskill-residual-int": methods("{reskill: {set: {residual: 5}}}"),
        "sac-buffer-0": methods("{sac: {set: {buffer_size: 0}}}"),
        "sac-tau-neg": methods("{sac: {set: {tau: -1}}}"),
        "bc-rl-unknown": methods("{bc-finetune: {set: {rl: nosuch}}}"),
        "bc-sac-batch-0": methods("{bc-finetune: {set: {sac.batch_size: 0}}}"),
        "hac-lr-neg": methods("{hac: {set: {lr: -1}}}"),
        "spirl-zdim-0": methods("{spirl: {set: {z_dim: 0}}}"),
        "parrot-layers-0": methods("{parrot: {set: {flow_layers: 0}}}"),
        "scripted-noise-neg": methods("{scripted: {set: {noise: -1}}}"),
        "her-strategy": methods("{sac-her: {set: {goal_selection_strategy: nosuch}}}"),
        "budget-steps-0": budget("{env_steps: 0, eval_every: 1}"),
        "budget-steps-neg": budget("{env_steps: -5, eval_every: 1}"),
        "budget-steps-bool": budget("{env_steps: true, eval_every: 1}"),
        "budget-steps-1e29": budget("{env_steps: 1e29, eval_every: 1}"),
        "budget-steps-float29": budget("{env_steps: 1.0e+29, eval_every: 1}"),
        "budget-steps-int29": budget("{env_steps: 100000000000000000000000000000, eval_every: 1}"),
        "budget-steps-str": budget("{env_steps: '100', eval_every: 1}"),
        "budget-every-0": budget("{env_steps: 512, eval_every: 0}"),
        "budget-episodes-0": budget("{env_steps: 512, eval_every: 256, eval_episodes: 0}"),
        "budget-episodes-huge": budget("{env_steps: 512, eval_every: 256, eval_episodes: 99999999999}"),
        "budget-ckpt-0": budget("{env_steps: 512, eval_every: 256, checkpoint_every: 0}"),
        "budget-missing": spec(budget=None),
        "budget-int": budget("5"),
        "budget-list": budget("[1, 2]"),
        "budget-unknown": budget("{env_steps: 512, eval_every: 256, evals: 3}"),
        "budget-every-nan": budget("{env_steps: 512, eval_every: .nan}"),
        "res-cpus-0": resources("{cpus_per_trial: 0}"),
        "res-cpus-huge": resources("{cpus_per_trial: 9999}"),
        "res-retries-neg": resources("{max_retries: -1}"),
        "res-retries-huge": resources("{max_retries: 100000}"),
        "res-cpus-bool": resources("{cpus_per_trial: true}"),
        "res-list": resources("[1]"),
        "art-unknown": artifacts("nosuch"),
        "art-profile-unknown": artifacts("{profile: nosuch}"),
        "art-episodes-0": artifacts("{dataset_episodes: 0}"),
        "art-workers-neg": artifacts("{dataset_workers: -1}"),
        "art-seed-neg": artifacts("{seed: -1}"),
        "art-noise-period-0": artifacts("{noise_period: 0}"),
        "art-episode-end": artifacts("{episode_end: nosuch}"),
        "art-int": artifacts("5"),
        "art-epochs-0": artifacts("{skill_epochs: 0}"),
        "art-episodes-huge": artifacts("{dataset_episodes: 18446744073709551616}"),
        "name-dotdot-slash": spec(name="name: ../outside"),
        "name-dotdot": spec(name="name: '..'"),
        "name-empty": spec(name="name: ''"),
        "name-slash": spec(name="name: a/b"),
        "name-int": spec(name="name: 5"),
        "name-dot": spec(name="name: '.'"),
        "name-missing": spec(name=None),
        "unknown-top-key": spec() + "budgett: {}\n",
        "dup-top-key": spec() + "name: u\n",
        "dup-method-key": spec(methods=f"methods:\n  ppo: {{set: {PPO}}}\n  ppo: {{}}"),
        "dup-budget-key": budget("{env_steps: 512, env_steps: 1024, eval_every: 256}"),
        "description-list": spec() + "description: [1, 2]\n",
        "yaml-scalar": "hello\n",
        "yaml-list": "- 1\n- 2\n",
        "yaml-empty": "",
        "yaml-comments": "# nothing\n",
        "yaml-unclosed": "name: [unclosed\n",
        "yaml-tab": "name: t\n\ttasks: [x]\n",
        "yaml-python-tag": "!!python/object/apply:os.system ['true']\n",
        "yaml-bomb": "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
        "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
        "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
        "g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]\nh: [*g, *g, *g, *g, *g, *g, *g, *g, *g]\n",
    }
    cases = [{"id": f"sweep-{k}", "files": {"s.yaml": v}, "argv": SWEEP} for k, v in specs.items()]
    binary = {
        "bin": bytes(range(256)) * 8,
        "utf16": spec().encode("utf-16"),
        "latin1": (spec() + "description: caf\xe9\n").encode("latin-1"),
        "nul": spec().encode() + b"\x00\x00name: x\n",
    }
    cases += [{"id": f"sweep-{k}", "files": {"s.yaml": v}, "argv": SWEEP} for k, v in binary.items()]
    ok = {"s.yaml": spec()}
    cases += [
        {"id": "sweep-spec-dir", "dirs": ["s.yaml"], "argv": SWEEP},
        {"id": "sweep-spec-missing", "argv": SWEEP},
        {"id": "sweep-spec-empty-arg", "argv": ["sweep", "", "--out", "res"]},
        {"id": "sweep-parallel-0", "files": ok, "argv": SWEEP + ["--parallel", "0"]},
        {"id": "sweep-parallel-neg", "files": ok, "argv": SWEEP + ["--parallel", "-1"]},
        {"id": "sweep-parallel-str", "files": ok, "argv": SWEEP + ["--parallel", "abc"]},
        {"id": "sweep-parallel-float", "files": ok, "argv": SWEEP + ["--parallel", "1e3"]},
        {"id": "sweep-parallel-huge", "files": ok, "argv": SWEEP + ["--parallel", "18446744073709551616"]},
        {"id": "sweep-out-file", "files": {**ok, "res": "x"}, "argv": SWEEP},
        {
            "id": "sweep-out-under-file",
            "files": {**ok, "f": "x"},
            "argv": ["sweep", "s.yaml", "--out", "f/res", "--quiet"],
        },
        {"id": "sweep-out-empty", "files": ok, "argv": ["sweep", "s.yaml", "--out", "", "--quiet"]},
        {"id": "sweep-dry-out-file", "files": {**ok, "res": "x"}, "argv": SWEEP + ["--dry-run"]},
        {"id": "sweep-address-garbage", "files": ok, "argv": SWEEP + ["--address", "not an address"]},
        {"id": "sweep-address-closed", "files": ok, "argv": SWEEP + ["--address", "127.0.0.1:1"]},
        {"id": "sweep-address-port", "files": ok, "argv": SWEEP + ["--address", "127.0.0.1:99999"]},
        {"id": "sweep-cache-file", "files": {**ok, "c": "x"}, "env": {"RESKILL_BENCH_CACHE": "{S}/c"}, "argv": SWEEP},
    ]
    return cases


RUN = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "512", "--quiet", "--out", "r"]


def run_cases() -> list[dict]:
    def r(**flags: str) -> list[str]:
        argv = list(RUN)
        for k, v in flags.items():
            argv += [f"--{k.replace('_', '-')}", v]
        return argv

    cases = [
        ("seed-neg", r(seed="-1")),
        ("seed-2p64", r(seed=str(2**64))),
        ("seed-2p32", r(seed=str(2**32))),
        ("seed-str", r(seed="abc")),
        ("seed-float", r(seed="1.5")),
        ("seed-nan", r(seed="nan")),
        ("seed-blank", r(seed=" ")),
        ("steps-0", r(steps="0")),
        ("steps-neg", r(steps="-10")),
        ("steps-1e29", r(steps="1e29")),
        ("steps-huge", r(steps="99999999999999999")),
        ("steps-empty", r(steps="")),
        ("every-0", r(eval_every="0")),
        ("every-neg", r(eval_every="-1")),
        ("every-huge", r(eval_every="1000000000000000")),
        ("episodes-0", r(eval_episodes="0")),
        ("episodes-neg", r(eval_episodes="-1")),
        ("episodes-huge", r(eval_episodes=str(2**64))),
        ("threads-0", r(threads="0")),
        ("threads-neg", r(threads="-1")),
        ("threads-huge", r(threads="100000")),
        ("method-empty", ["run", "--method", "", "--task", "fetch-slippery-push", "--out", "r"]),
        ("method-unknown", ["run", "--method", "nosuch", "--task", "fetch-slippery-push", "--out", "r"]),
        ("method-notclass", ["run", "--method", "os:path", "--task", "fetch-slippery-push", "--out", "r"]),
        ("method-nomodule", ["run", "--method", "nosuchmod:X", "--task", "fetch-slippery-push", "--out", "r"]),
        ("method-slash", ["run", "--method", "../outside", "--task", "fetch-slippery-push"]),
        ("task-unknown", ["run", "--method", "ppo", "--task", "nosuch", "--out", "r"]),
        ("task-empty", ["run", "--method", "ppo", "--task", "", "--out", "r"]),
        ("set-noeq", r(set="foo")),
        ("set-nokey", r(set="=1")),
        ("set-unknown", r(set="nope=1")),
        ("set-n_steps-neg", r(set="n_steps=-500")),
        ("set-batch-0", r(set="batch_size=0")),
        ("set-n_steps-bool", r(set="n_steps=true")),
        ("set-lr-nan", r(set="learning_rate=nan")),
        ("set-lr-inf", r(set="learning_rate=inf")),
        ("set-arch-str", r(set="net_arch=abc")),
        ("set-n_steps-1e40", r(set="n_steps=1e40")),
        ("set-badyaml", r(set="n_steps=[1")),
        ("set-epochs-huge", r(set="n_epochs=99999999999999999999")),
        ("set-gamma-neg", r(set="gamma=-0.5")),
        ("set-nested-unknown", r(set="net_arch.x=3")),
        ("reskill-set-hl", ["run", "--method", "reskill", "--task", "fetch-slippery-push", "--set", "hl.nope=1"]),
        (
            "reskill-set-skills",
            ["run", "--method", "reskill", "--task", "fetch-slippery-push", "--set", "skills.z_dim=-1"],
        ),
        (
            "reskill-set-bool",
            ["run", "--method", "reskill", "--task", "fetch-slippery-push", "--set", "rollout_steps=true"],
        ),
        ("artifacts-unknown", r(artifacts="nosuch")),
        ("out-empty", RUN[:-2] + ["--out", ""]),
        ("unknown-flag", RUN + ["--nope"]),
        ("missing-method", ["run", "--task", "fetch-slippery-push"]),
    ]
    out = [{"id": f"run-{k}", "argv": v} for k, v in cases]
    out += [
        {"id": "run-out-file", "files": {"r": "x"}, "argv": RUN},
        {"id": "run-out-under-file", "files": {"f": "x"}, "argv": RUN[:-1] + ["f/r"]},
        {"id": "run-out-other-config", "files": {"r/config.json": json.dumps({"hash": "0000"})}, "argv": RUN},
        {"id": "run-out-garbage-config", "files": {"r/config.json": "{not json"}, "argv": RUN},
        {"id": "run-checkpoint-empty", "checkpoint": b"", "argv": RUN},
        {"id": "run-checkpoint-garbage", "checkpoint": b"garbage" * 100, "argv": RUN},
        {"id": "run-cache-file", "files": {"c": "x"}, "env": {"RESKILL_BENCH_CACHE": "{S}/c"}, "argv": RUN},
    ]
    return out


def collect_cases() -> list[dict]:
    t = ["collect", "fetch-place-multigoal", "--no-progress"]
    n = ["--episodes", "2"]
    cases = [
        ("episodes-0", t + ["--episodes", "0"]),
        ("episodes-neg", t + ["--episodes", "-1"]),
        ("episodes-2p64", t + ["--episodes", str(2**64)]),
        ("episodes-str", t + ["--episodes", "abc"]),
        ("episodes-missing", t),
        ("seed-neg", t + n + ["--seed", "-1"]),
        ("seed-2p33", t + n + ["--seed", str(2**33)]),
        ("workers-0", t + n + ["--workers", "0"]),
        ("workers-neg", t + n + ["--workers", "-1"]),
        ("workers-huge", t + n + ["--workers", "100000"]),
        ("noise-neg", t + n + ["--noise", "-0.1"]),
        ("noise-nan", t + n + ["--noise", "nan"]),
        ("noise-inf", t + n + ["--noise", "inf"]),
        ("noise-2", t + n + ["--noise", "2"]),
        ("period-0", t + n + ["--noise-period", "0"]),
        ("period-nan", t + n + ["--noise-period", "nan"]),
        ("end-unknown", t + n + ["--episode-end", "nosuch"]),
        ("task-unknown", ["collect", "nosuch"] + n),
        ("task-nodemos", ["collect", "fetch-push-stock"] + n),
        ("out-empty", t + n + ["--out", ""]),
    ]
    out = [{"id": f"collect-{k}", "argv": v} for k, v in cases]
    out += [
        {"id": "collect-out-dir", "dirs": ["d"], "argv": t + n + ["--out", "d"]},
        {"id": "collect-out-under-file", "files": {"f": "x"}, "argv": t + n + ["--out", "f/d.hdf5"]},
        {"id": "collect-out-garbage", "files": {"d.hdf5": "x" * 100}, "argv": t + n + ["--out", "d.hdf5"]},
        {"id": "collect-out-empty-file", "files": {"d.hdf5": ""}, "argv": t + n + ["--out", "d.hdf5"]},
        {"id": "collect-cache-file", "files": {"c": "x"}, "argv": t + n + ["--cache", "c"]},
        {"id": "collect-cache-under-file", "files": {"c": "x"}, "argv": t + n + ["--cache", "c/d"]},
    ]
    return out


def train_cases() -> list[dict]:
    d = "{FIX}/data.hdf5"
    cases = [
        ("missing", ["train-skills", "nope.hdf5"]),
        ("set-unknown", ["train-skills", d, "--set", "nope=1"]),
        ("set-epochs-0", ["train-skills", d, "--set", "epochs=0"]),
        ("set-epochs-neg", ["train-skills", d, "--set", "epochs=-1"]),
        ("set-lr-nan", ["train-skills", d, "--set", "lr=nan"]),
        ("set-zdim-str", ["train-skills", d, "--set", "z_dim=abc"]),
        ("set-beta-neg", ["train-skills", d, "--set", "beta=-1"]),
        ("set-noeq", ["train-skills", d, "--set", "epochs"]),
        ("set-horizon-huge", ["train-skills", d, "--set", "horizon=99999999999"]),
        ("set-hidden-0", ["train-skills", d, "--set", "decoder_hidden=0"]),
        ("config-unknown", ["train-skills", d, "--config", "nosuch"]),
        ("model-unknown", ["train-skills", d, "--model", "nosuch"]),
        ("threads-0", ["train-skills", d, "--threads", "0"]),
        ("threads-neg", ["train-skills", d, "--threads", "-5"]),
    ]
    out = [{"id": f"train-{k}", "argv": v} for k, v in cases]
    out += [
        {"id": "train-empty-file", "files": {"e.hdf5": ""}, "argv": ["train-skills", "e.hdf5"]},
        {"id": "train-garbage", "files": {"e.hdf5": "garbage" * 50}, "argv": ["train-skills", "e.hdf5"]},
        {"id": "train-dir-no-data", "dirs": ["d"], "argv": ["train-skills", "d"]},
        {"id": "train-out-dir", "dirs": ["o"], "argv": ["train-skills", d, "--out", "o"]},
        {"id": "train-out-under-file", "files": {"f": "x"}, "argv": ["train-skills", d, "--out", "f/m.pt"]},
        {"id": "train-cache-file", "files": {"c": "x"}, "argv": ["train-skills", d, "--cache", "c"]},
    ]
    return out


def eval_cases() -> list[dict]:
    m = "{FIX}/model.pt"
    e = ["skills-eval", m, "--task", "fetch-slippery-push", "--no-progress", "--fidelity-episodes", "0"]
    cases = [
        ("model-missing", ["skills-eval", "nope.pt", "--task", "fetch-slippery-push"]),
        ("task-unknown", ["skills-eval", m, "--task", "nosuch"]),
        ("object-unknown", e + ["--object", "nosuch"]),
        ("samples-0", e + ["--samples", "0"]),
        ("samples-neg", e + ["--samples", "-1"]),
        ("samples-2p64", e + ["--samples", str(2**64)]),
        ("threshold-0", e + ["--threshold", "0"]),
        ("threshold-neg", e + ["--threshold", "-1"]),
        ("threshold-nan", e + ["--threshold", "nan"]),
        ("threshold-inf", e + ["--threshold", "inf"]),
        ("seed-neg", e + ["--seed", "-1"]),
        ("spe-0", e + ["--skills-per-episode", "0"]),
        ("fidelity-neg", e + ["--fidelity-episodes", "-1"]),
        ("dataset-missing", e + ["--dataset", "nope.hdf5"]),
        ("task-dims", ["skills-eval", m, "--task", "fetch-hook"]),
    ]
    out = [{"id": f"eval-{k}", "argv": v} for k, v in cases]
    out += [
        {
            "id": "eval-model-empty",
            "files": {"m.pt": ""},
            "argv": ["skills-eval", "m.pt", "--task", "fetch-slippery-push"],
        },
        {
            "id": "eval-model-garbage",
            "files": {"m.pt": "garbage" * 50},
            "argv": ["skills-eval", "m.pt", "--task", "fetch-slippery-push"],
        },
        {"id": "eval-model-dir", "dirs": ["md"], "argv": ["skills-eval", "md", "--task", "fetch-slippery-push"]},
        {
            "id": "eval-model-foreign",
            "torch": {"m.pt": {"a": 1}},
            "argv": ["skills-eval", "m.pt", "--task", "fetch-slippery-push"],
        },
        {"id": "eval-out-dir", "dirs": ["o"], "argv": e + ["--out", "o"]},
        {"id": "eval-out-under-file", "files": {"f": "x"}, "argv": e + ["--out", "f/o.json"]},
        {"id": "eval-dataset-garbage", "files": {"g.hdf5": "garbage"}, "argv": e + ["--dataset", "g.hdf5"]},
    ]
    return out


def misc_cases() -> list[dict]:
    b = ["bench", "env"]
    cases = [
        ("bench-steps-0", b + ["--steps", "0"]),
        ("bench-steps-neg", b + ["--steps", "-10"]),
        ("bench-rounds-0", b + ["--rounds", "0"]),
        ("bench-rounds-neg", b + ["--rounds", "-1"]),
        ("bench-task-unknown", b + ["--task", "nosuch"]),
        ("bench-seed-neg", b + ["--seed", "-1"]),
        ("bench-suite-unknown", b + ["--suite", "nosuch"]),
        ("bench-steps-2p64", b + ["--steps", str(2**64)]),
        ("bench-nowhat", ["bench"]),
        ("bench-what-unknown", ["bench", "nosuch"]),
        ("tasks-suite-unknown", ["tasks", "--suite", "nosuchsuite"]),
        ("tasks-role-unknown", ["tasks", "--role", "nosuch"]),
        ("tasks-suite-empty", ["tasks", "--suite", ""]),
        ("methods-flag", ["methods", "--nope"]),
        ("verb-unknown", ["nosuchverb"]),
        ("no-verb", []),
        ("report-missing", ["report", "nope"]),
        ("report-reps-0", ["report", "nope", "--reps", "0"]),
    ]
    out = [{"id": k, "argv": v} for k, v in cases]
    out += [
        {"id": "report-dir-is-file", "files": {"d": "x"}, "argv": ["report", "d"]},
        {"id": "report-empty-dir", "dirs": ["d"], "argv": ["report", "d"]},
    ]
    return out


def more_cases() -> list[dict]:
    """A second round, written after the first passed: settings of every method, more spec fields, the
    lock, and the verbs other modules own (render, export-minari, report)."""
    r = RUN
    sets = {
        "preset": ["ppo", "preset=nosuch"],
        "arch-0": ["ppo", "net_arch=[0]"],
        "lambda": ["ppo", "gae_lambda=1.5"],
        "clip-0": ["ppo", "clip_range=0"],
        "ent-neg": ["ppo", "ent_coef=-1"],
        "sac-starts": ["sac", "learning_starts=-1"],
        "sac-freq-0": ["sac", "train_freq=0"],
        "hac-H": ["hac", "H=-1"],
        "spirl-horizon": ["spirl", "horizon=0"],
        "scripted-ctrl": ["scripted", "controller=nosuch"],
        "bc-ppo-steps": ["bc-finetune", "ppo.n_steps=0"],
        "parrot-lr": ["parrot", "flow_lr=-1"],
        "her-goals": ["sac-her", "n_sampled_goal=-1"],
        "reskill-gamma": ["reskill-no-prior", "hl.gamma=2"],
        "reskill-gate": ["reskill", "gate_C=nan"],
        "reskill-beta": ["reskill", "skills.beta=-1"],
    }
    out = []
    for k, (m, kv) in sets.items():
        argv = [
            "run",
            "--method",
            m,
            "--task",
            "fetch-slippery-push",
            "--steps",
            "512",
            "--quiet",
            "--out",
            "r",
            "--set",
            kv,
        ]
        if m == "bc-finetune":
            argv += ["--set", "rl=ppo"]
        out.append({"id": f"run2-set-{k}", "argv": argv})
    flags = {
        "seed-1e3": ["--seed", "1e3"],
        "steps-float": ["--steps", "5.5"],
        "threads-float": ["--threads", "1.5"],
        "episodes-1e9": ["--eval-episodes", "1e9"],
        "out-devnull": ["--out", "/dev/null"],
    }
    out += [{"id": f"run2-{k}", "argv": r + v} for k, v in flags.items()]
    out.append(
        {"id": "run2-no-demo-task", "argv": ["run", "--method", "reskill", "--task", "fetch-push-stock", "--quiet"]}
    )
    specs = {
        "arch-bool": methods("{ppo: {set: {net_arch: [16, true]}}}"),
        "preset": methods("{ppo: {set: {preset: nosuch}}}"),
        "no-demo-task": spec(tasks="tasks: [fetch-push-stock]", methods="methods: {reskill: {}}"),
        "cpus-64": resources("{cpus_per_trial: 64}"),
        "cpus-float": resources("{cpus_per_trial: 1.5}"),
        "seeds-mixed": spec(seeds="seeds: [0, '1']"),
        "episodes-neg": budget("{env_steps: 512, eval_every: 256, eval_episodes: -1}"),
        "art-seed-huge": artifacts("{profile: small, seed: 1099511627776}"),
        "art-period-inf": artifacts("{noise_period: .inf}"),
        "art-episodes-bool": artifacts("{dataset_episodes: true}"),
        "name-space": spec(name="name: 'a b'"),
        "name-long": spec(name="name: " + "n" * 200),
        "deep": "a: " + "[" * 5000 + "]" * 5000 + "\n",
        "set-null-key": methods("{ppo: {set: {null: 1}}}"),
        "methods-null": spec(methods="methods: null"),
        "top-int-key": spec() + "1: x\n",
        "set-dict-value": methods("{ppo: {set: {n_steps: {a: 1}}}}"),
    }
    out += [{"id": f"sweep2-{k}", "files": {"s.yaml": v}, "argv": SWEEP} for k, v in specs.items()]
    out += [
        {"id": "sweep2-lock-held", "files": {"s.yaml": spec()}, "holder": "res/.sweep.lock", "argv": SWEEP},
        {"id": "sweep2-lock-garbage", "files": {"s.yaml": spec(), "res/.sweep.lock": "garbage"}, "argv": SWEEP},
        {
            "id": "sweep2-address-auto-none",
            "files": {"s.yaml": spec()},
            "argv": SWEEP + ["--address", "ray://127.0.0.1:1"],
        },
    ]
    c = ["collect", "fetch-place-multigoal", "--no-progress", "--episodes", "2"]
    out += [
        {"id": f"collect2-{k}", "argv": c + v}
        for k, v in {
            "episodes-1e3": ["--episodes", "1e3"],
            "period-inf": ["--noise-period", "inf"],
            "workers-float": ["--workers", "1.5"],
            "seed-nan": ["--seed", "nan"],
            "out-devnull": ["--out", "/dev/null"],
            "cache-empty": ["--cache", ""],
        }.items()
    ]
    d = "{FIX}/data.hdf5"
    out += [
        {"id": f"train2-{k}", "argv": ["train-skills", d] + v}
        for k, v in {
            "horizon-0": ["--set", "horizon=0"],
            "zdim-1": ["--set", "z_dim=1"],
            "batch-0": ["--set", "batch_size=0"],
            "val-1.5": ["--set", "val_fraction=1.5"],
            "hidden-str": ["--set", "decoder_hidden=abc"],
            "kl-unknown": ["--set", "kl_reduction=nosuch"],
            "act-unknown": ["--set", "decoder_activation=nosuch"],
            "out-empty": ["--out", ""],
            "threads-huge": ["--threads", "99999"],
            "set-twice": ["--set", "epochs=2", "--set", "epochs=3"],
        }.items()
    ]
    out.append({"id": "train2-foreign-h5", "h5": "f.hdf5", "argv": ["train-skills", "f.hdf5"]})
    e = ["skills-eval", "{FIX}/model.pt", "--task", "fetch-slippery-push", "--no-progress", "--fidelity-episodes", "0"]
    out += [
        {"id": f"eval2-{k}", "argv": e + v}
        for k, v in {
            "spe-neg": ["--skills-per-episode", "-1"],
            "samples-str": ["--samples", "abc"],
            "threshold-11": ["--threshold", "11"],
            "fidelity-2p64": ["--fidelity-episodes", str(2**64)],
            "out-empty": ["--out", ""],
            "out-devnull": ["--out", "/dev/null"],
            "task-empty": ["--task", ""],
        }.items()
    ]
    out += [
        {"id": f"bench2-{k}", "argv": ["bench", "env"] + v}
        for k, v in {
            "steps-str": ["--steps", "abc"],
            "rounds-2p64": ["--rounds", str(2**64)],
            "seed-2p40": ["--seed", str(2**40)],
            "task-empty": ["--task", ""],
        }.items()
    ]
    out += [
        {"id": "tasks2-role-empty", "argv": ["tasks", "--role", ""]},
        {"id": "methods2-extra", "argv": ["methods", "--json", "extra"]},
    ]
    out += [
        {"id": f"other-{k}", "argv": v}
        for k, v in {
            "render-nothing": ["render"],
            "render-missing": ["render", "nope"],
            "render-no-task": ["render", "--method", "scripted"],
            "render-episodes-0": ["render", "nope", "--episodes", "0"],
            "render-size-0": ["render", "nope", "--size", "0"],
            "minari-missing": ["export-minari", "nope.hdf5", "--id", "x"],
            "minari-bad-id": ["export-minari", "{FIX}/data.hdf5", "--id", "../x"],
            "minari-no-id": ["export-minari", "{FIX}/data.hdf5"],
            "report-reps-neg": ["report", "nope", "--reps", "-1"],
        }.items()
    ]
    # A third round, from probing every flat method's numeric settings at 0, 1, -1 and 2 by building it.
    out += [
        {"id": "run3-ppo-batch-1", "argv": RUN + ["--set", "batch_size=1"]},
        {"id": "run3-ppo-nsteps-1", "argv": RUN + ["--set", "n_steps=1"]},
        {"id": "run3-scripted-no-demos", "argv": ["run", "--method", "scripted", "--task", "fetch-reach-stock"]},
        {"id": "sweep3-ppo-batch-1", "files": {"s.yaml": methods("{ppo: {set: {batch_size: 1}}}")}, "argv": SWEEP},
        {
            "id": "sweep3-scripted-no-demos",
            "argv": SWEEP,
            "files": {"s.yaml": spec(tasks="tasks: [fetch-reach-stock]", methods="methods: {scripted: {}}")},
        },
        {
            "id": "sweep3-her-starts",
            "files": {"s.yaml": methods("{sac-her: {set: {learning_starts: 10}}}")},
            "argv": SWEEP,
        },
    ]
    return out


def all_cases() -> list[dict]:
    return sweep_cases() + run_cases() + collect_cases() + train_cases() + eval_cases() + misc_cases() + more_cases()


# -------------------------------------------------------------------------------------------------
BOOT = """import sys, os
root = os.environ.pop("BAD_INPUTS_ROOT", "")
if root:
    import importlib
    for name in [m for m in sys.modules if m.startswith("__editable__") and m.endswith("finder")]:
        f = sys.modules[name]
        for k, v in list(f.MAPPING.items()):
            f.MAPPING[k] = v.replace(os.environ["BAD_INPUTS_ORIG"], root, 1)
from reskill_bench.cli import main
sys.exit(main(sys.argv[1:]))
"""


def make_fixtures(fix: Path) -> None:
    """A tiny dataset and an untrained skill model that fits fetch-slippery-push (built once)."""
    fix.mkdir(parents=True, exist_ok=True)
    code = f"""
from reskill_bench.data.collect import collect_dataset
from reskill_bench.reskill.skill_config import get_config
from reskill_bench.reskill.model import SkillModel, save_skill_model
collect_dataset("fetch-place-multigoal", 3, seed=0, workers=1, out={str(fix / "data.hdf5")!r}, progress=False)
save_skill_model(SkillModel(get_config("paper"), 28, 4), {str(fix / "model.pt")!r})
"""
    env = {**os.environ, "HOME": str(fix), "RESKILL_BENCH_CACHE": str(fix / "cache")}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=fix)


def snapshot(d: Path) -> dict[str, tuple]:
    return {str(p.relative_to(d)): (p.stat().st_size, p.stat().st_mtime_ns) for p in d.rglob("*")}


def checkpoint_file(case_dir: Path, argv: list[str], env: dict) -> Path:
    """Where `run` (argv) looks for its checkpoint, computed by the harness itself."""
    code = (
        "import sys, json\nfrom reskill_bench.runner import TrialConfig, resolve_config, checkpoint_path\n"
        "from pathlib import Path\n"
        "t = TrialConfig(task='fetch-slippery-push', method='ppo', seed=0, env_steps=512, eval_every=51)\n"
        "print(checkpoint_path(resolve_config(t)[3], Path('r')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=case_dir, check=True
    )
    return Path(out.stdout.strip().splitlines()[-1])


def _forked(argv: list[str], env: dict, cwd: Path, timeout: float) -> tuple:
    """The CLI in a forked child of this process (the imports already done): a quick approximation of a
    fresh process for iterating on fixes; the subprocess mode is the measurement."""
    import signal
    import tempfile as tf

    out_f, err_f = cwd.parent / "stdout.txt", cwd.parent / "stderr.txt"
    pid = os.fork()
    if pid == 0:  # the child
        try:
            os.environ.clear()
            os.environ.update(env)
            tf.tempdir = None
            os.chdir(cwd)
            for fd, f in ((1, out_f), (2, err_f)):
                h = os.open(f, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
                os.dup2(h, fd)
            sys.stdout = open(1, "w", closefd=False)
            sys.stderr = open(2, "w", closefd=False)
            from reskill_bench.cli import main as cli_main

            code = cli_main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:  # noqa: BLE001
            import traceback

            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    t0 = time.time()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.time() - t0 > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            status = None
            break
        time.sleep(0.05)
    rc = "timeout" if status is None else os.waitstatus_to_exitcode(status)
    return rc, out_f.read_text(errors="replace"), err_f.read_text(errors="replace")


def run_case(case: dict, base: Path, fix: Path, root: str | None, timeout: float, fork: bool = False) -> dict:
    d = base / case["id"]
    scratch, tmp, outside = d / "scratch", d / "tmp", d / "outside"
    for p in (scratch, tmp, outside):
        p.mkdir(parents=True)
    (outside / "keep.txt").write_text("keep\n")
    sub = lambda s: s.replace("{S}", str(scratch)).replace("{FIX}", str(fix))  # noqa: E731
    for rel, content in case.get("files", {}).items():
        p = scratch / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    for rel in case.get("dirs", []):
        (scratch / rel).mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "RESKILL_", "XDG_"))}
    env.update(
        {
            "HOME": str(scratch),
            "XDG_CACHE_HOME": str(scratch / ".xdg-cache"),
            "RESKILL_BENCH_CACHE": str(scratch / "cache"),
            "TMPDIR": str(tmp),
            "OMP_NUM_THREADS": "1",
        }
    )
    env.update({k: sub(v) for k, v in case.get("env", {}).items()})
    if root:
        env.update({"BAD_INPUTS_ROOT": root, "BAD_INPUTS_ORIG": str(HERE.parent)})
    for rel, obj in case.get("torch", {}).items():
        subprocess.run([sys.executable, "-c", f"import torch; torch.save({obj!r}, {str(scratch / rel)!r})"], check=True)
    holder = None
    if "holder" in case:  # a live process named as the lock's holder
        holder = subprocess.Popen(["sleep", "600"])
        lock = scratch / case["holder"]
        lock.parent.mkdir(parents=True, exist_ok=True)
        import socket

        lock.write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(), "started": "now"}))
    if "h5" in case:
        subprocess.run(
            [
                sys.executable,
                "-c",
                f"import h5py; h5py.File({str(scratch / case['h5'])!r}, 'w').create_dataset('x', data=[1, 2])",
            ],
            check=True,
        )
    if "checkpoint" in case:
        ck = checkpoint_file(scratch, case["argv"], env)
        ck.parent.mkdir(parents=True, exist_ok=True)
        ck.write_bytes(case["checkpoint"])
    before = snapshot(outside)
    argv = [sub(a) for a in case["argv"]]
    t0 = time.time()
    if fork:
        rc, out, err = _forked(argv, env, scratch, timeout)
    else:
        try:
            p = subprocess.run(
                [sys.executable, "-c", BOOT, *argv],
                capture_output=True,
                text=True,
                env=env,
                cwd=scratch,
                timeout=timeout,
                errors="replace",
            )
            rc, out, err = p.returncode, p.stdout, p.stderr
        except subprocess.TimeoutExpired as exc:
            rc, out, err = "timeout", str(exc.stdout or ""), str(exc.stderr or "")
    if holder is not None:
        holder.kill()
        holder.wait()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    problems = []
    if rc != 2:
        problems.append(f"exit {rc}")
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines")
    if "Traceback" in out + err:
        problems.append("traceback")
    if any(tmp.iterdir()):
        problems.append(f"created in TMPDIR: {sorted(p.name for p in tmp.iterdir())[:3]}")
    if snapshot(outside) != before:
        problems.append("changed outside/")
    return {
        "id": case["id"],
        "ok": not problems,
        "problems": problems,
        "stderr": lines[-3:],
        "s": round(time.time() - t0, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-k", default="", help="only cases whose id contains this")
    ap.add_argument("-j", type=int, default=2, help="cases at once (default 2)")
    ap.add_argument("-v", action="store_true", help="print every case's stderr")
    ap.add_argument("--root", default=None, help="another checkout to test (remaps the editable install)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per case (default 120)")
    ap.add_argument("--json", default=None, help="write the results to this file")
    ap.add_argument(
        "--fork",
        action="store_true",
        help="run each case in a forked child of one process that imported the CLI (fast, one at a time)",
    )
    args = ap.parse_args()
    cases = [c for c in all_cases() if args.k in c["id"]]
    base = Path(tempfile.mkdtemp(prefix="bad-inputs-"))
    try:
        make_fixtures(base / "fixtures")
        if args.fork:
            import reskill_bench.cli  # noqa: F401  (the imports every child shares)
            import reskill_bench.runner  # noqa: F401
            import reskill_bench.sweep.driver  # noqa: F401

            results = [run_case(c, base, base / "fixtures", None, args.timeout, fork=True) for c in cases]
        else:
            with ThreadPoolExecutor(args.j) as pool:
                results = list(pool.map(lambda c: run_case(c, base, base / "fixtures", args.root, args.timeout), cases))
    finally:
        shutil.rmtree(base, ignore_errors=True)
    bad = [r for r in results if not r["ok"]]
    for r in results:
        if args.v or not r["ok"]:
            mark = "ok  " if r["ok"] else "FAIL"
            print(f"{mark} {r['id']:<32} {'; '.join(r['problems'])}  | {' / '.join(r['stderr'])[:300]}")
    n = len(results)
    print(f"{n - len(bad)} of {n} cases pass ({100 * (n - len(bad)) / max(n, 1):.1f} %)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
