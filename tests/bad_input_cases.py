"""The malformed command lines of tests/test_bad_input_cli.py: those tests/test_bad_input.py does not hold.

Each case is a dict: ``id``, ``argv`` and what the scratch directory holds before the call: ``files``
(relative path -> text or bytes), ``dirs``, ``env`` (``{S}`` is the scratch directory), ``torch`` (files
saved with ``torch.save``), ``h5`` (an HDF5 file that is no dataset), ``holder`` (a lock file naming a live
process), ``checkpoint`` (bytes written where ``run`` looks for its checkpoint). ``{FIX}`` in an argument is
the fixtures directory: ``data.hdf5`` (a 3-episode dataset) and ``model.pt`` (an untrained skill model).
"""

from __future__ import annotations

from test_bad_input import PPO, spec  # the same valid base spec as the in-process cases


def methods(body: str) -> str:
    return spec(methods=f"methods: {body}")


def budget(body: str) -> str:
    return spec(budget=f"budget: {body}")


def resources(body: str) -> str:
    return spec(resources=f"resources: {body}")


def artifacts(body: str) -> str:
    return spec(artifacts=f"artifacts: {body}")


SWEEP = ["sweep", "s.yaml", "--out", "res", "--quiet"]
RUN = ["run", "--method", "ppo", "--task", "fetch-slippery-push", "--steps", "512", "--quiet", "--out", "r"]
COLLECT = ["collect", "fetch-place-multigoal", "--no-progress", "--episodes", "2"]
DATA, MODEL = "{FIX}/data.hdf5", "{FIX}/model.pt"
EVAL = ["skills-eval", MODEL, "--task", "fetch-slippery-push", "--no-progress", "--fidelity-episodes", "0"]

SPECS = {
    "seeds-list-bool": spec(seeds="seeds: [true]"),
    "seeds-str": spec(seeds="seeds: '3'"),
    "seeds-map": spec(seeds="seeds: {a: 1}"),
    "seeds-null": spec(seeds="seeds: null"),
    "seeds-list-float": spec(seeds="seeds: [1.0e+29]"),
    "seeds-mixed": spec(seeds="seeds: [0, '1']"),
    "tasks-int": spec(tasks="tasks: [123]"),
    "tasks-null": spec(tasks="tasks: null"),
    "tasks-map": spec(tasks="tasks: {a: 1}"),
    "methods-empty": methods("{}"),
    "methods-null": spec(methods="methods: null"),
    "label-dotdot": methods('{"..": {method: ppo}}'),
    "label-abs": methods('{"/tmp/x": {method: ppo}}'),
    "label-newline": methods('{"a\\nb": {method: ppo}}'),
    "label-hidden": methods('{".hidden": {method: ppo}}'),
    "label-int": methods("{5: {method: ppo}}"),
    "label-long": methods("{" + "x" * 300 + ": {method: ppo}}"),
    "set-lr-inf": methods("{ppo: {set: {learning_rate: .inf}}}"),
    "set-list": methods("{ppo: {set: [1, 2]}}"),
    "set-arch-neg": methods("{ppo: {set: {net_arch: [-1]}}}"),
    "set-arch-str": methods("{ppo: {set: {net_arch: abc}}}"),
    "set-arch-bool": methods("{ppo: {set: {net_arch: [16, true]}}}"),
    "set-n_steps-huge": methods("{ppo: {set: {n_steps: 99999999999999999999}}}"),
    "set-preset": methods("{ppo: {set: {preset: nosuch}}}"),
    "set-null-key": methods("{ppo: {set: {null: 1}}}"),
    "set-dict-value": methods("{ppo: {set: {n_steps: {a: 1}}}}"),
    "method-int": methods("{ppo: 5}"),
    "method-module": methods('{x: {method: "no.such.module:Cls"}}'),
    "method-list": methods("{ppo: [1]}"),
    "method-extra-key": methods("{ppo: {sett: {}}}"),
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
    "budget-steps-neg": budget("{env_steps: -5, eval_every: 1}"),
    "budget-steps-1e29": budget("{env_steps: 1e29, eval_every: 1}"),  # YAML 1.1: a string, not a float
    "budget-steps-int29": budget("{env_steps: 100000000000000000000000000000, eval_every: 1}"),
    "budget-steps-str": budget("{env_steps: '100', eval_every: 1}"),
    "budget-every-0": budget("{env_steps: 512, eval_every: 0}"),
    "budget-every-nan": budget("{env_steps: 512, eval_every: .nan}"),
    "budget-episodes-0": budget("{env_steps: 512, eval_every: 256, eval_episodes: 0}"),
    "budget-episodes-neg": budget("{env_steps: 512, eval_every: 256, eval_episodes: -1}"),
    "budget-ckpt-0": budget("{env_steps: 512, eval_every: 256, checkpoint_every: 0}"),
    "budget-int": budget("5"),
    "budget-list": budget("[1, 2]"),
    "budget-unknown": budget("{env_steps: 512, eval_every: 256, evals: 3}"),
    "res-cpus-huge": resources("{cpus_per_trial: 9999}"),
    "res-cpus-64": resources("{cpus_per_trial: 64}"),
    "res-cpus-float": resources("{cpus_per_trial: 1.5}"),
    "res-cpus-bool": resources("{cpus_per_trial: true}"),
    "res-retries-huge": resources("{max_retries: 100000}"),
    "res-list": resources("[1]"),
    "art-unknown": artifacts("nosuch"),
    "art-workers-neg": artifacts("{dataset_workers: -1}"),
    "art-seed-neg": artifacts("{seed: -1}"),
    "art-seed-huge": artifacts("{profile: small, seed: 1099511627776}"),
    "art-noise-period-0": artifacts("{noise_period: 0}"),
    "art-period-inf": artifacts("{noise_period: .inf}"),
    "art-episode-end": artifacts("{episode_end: nosuch}"),
    "art-epochs-0": artifacts("{skill_epochs: 0}"),
    "art-episodes-huge": artifacts("{dataset_episodes: 18446744073709551616}"),
    "art-episodes-bool": artifacts("{dataset_episodes: true}"),
    "name-empty": spec(name="name: ''"),
    "name-slash": spec(name="name: a/b"),
    "name-int": spec(name="name: 5"),
    "name-dot": spec(name="name: '.'"),
    "name-space": spec(name="name: 'a b'"),
    "name-long": spec(name="name: " + "n" * 200),
    "name-missing": spec(name=None),
    "dup-method-key": spec(methods=f"methods:\n  ppo: {{set: {PPO}}}\n  ppo: {{}}"),
    "description-list": spec() + "description: [1, 2]\n",
    "top-int-key": spec() + "1: x\n",
    "yaml-comments": "# nothing\n",
    "yaml-tab": "name: t\n\ttasks: [x]\n",
    "yaml-deep": "a: " + "[" * 5000 + "]" * 5000 + "\n",
    "latin1": (spec() + "description: caf\xe9\n").encode("latin-1"),
}

OK = {"s.yaml": spec()}
SWEEP_CASES = [{"id": f"sweep-{k}", "files": {"s.yaml": v}, "argv": SWEEP} for k, v in SPECS.items()] + [
    {"id": "sweep-spec-empty-arg", "argv": ["sweep", "", "--out", "res"]},
    {"id": "sweep-parallel-neg", "files": OK, "argv": SWEEP + ["--parallel", "-1"]},
    {"id": "sweep-parallel-float", "files": OK, "argv": SWEEP + ["--parallel", "1e3"]},
    {"id": "sweep-parallel-huge", "files": OK, "argv": SWEEP + ["--parallel", "18446744073709551616"]},
    {"id": "sweep-dry-out-file", "files": {**OK, "res": "x"}, "argv": SWEEP + ["--dry-run"]},
    {"id": "sweep-address-closed", "files": OK, "argv": SWEEP + ["--address", "127.0.0.1:1"]},
    {"id": "sweep-address-ray-client", "files": OK, "argv": SWEEP + ["--address", "ray://127.0.0.1:1"]},
    {"id": "sweep-cache-file", "files": {**OK, "c": "x"}, "env": {"RESKILL_BENCH_CACHE": "{S}/c"}, "argv": SWEEP},
    {"id": "sweep-lock-garbage", "files": {**OK, "res/.sweep.lock": "garbage"}, "argv": SWEEP},
    {"id": "sweep-lock-held", "files": OK, "holder": "res/.sweep.lock", "argv": SWEEP},  # trials to run
]


def _run(*extra: str, method: str = "ppo") -> list[str]:
    return ["run", "--method", method, "--task", "fetch-slippery-push", "--steps", "512", "--quiet", "--out", "r",
            *extra]


RUN_FLAGS = {
    "seed-2p32": ["--seed", str(2**32)], "seed-str": ["--seed", "abc"], "seed-float": ["--seed", "1.5"],
    "seed-blank": ["--seed", " "], "seed-1e3": ["--seed", "1e3"],
    "steps-neg": ["--steps", "-10"], "steps-huge": ["--steps", "99999999999999999"], "steps-empty": ["--steps", ""],
    "steps-float": ["--steps", "5.5"],
    "every-neg": ["--eval-every", "-1"], "every-huge": ["--eval-every", "1000000000000000"],
    "episodes-0": ["--eval-episodes", "0"], "episodes-huge": ["--eval-episodes", str(2**64)],
    "episodes-1e9": ["--eval-episodes", "1e9"],
    "threads-huge": ["--threads", "100000"], "threads-float": ["--threads", "1.5"],
    "set-nokey": ["--set", "=1"], "set-lr-nan": ["--set", "learning_rate=nan"],
    "set-arch-str": ["--set", "net_arch=abc"], "set-n_steps-1e40": ["--set", "n_steps=1e40"],
    "set-badyaml": ["--set", "n_steps=[1"], "set-epochs-huge": ["--set", "n_epochs=99999999999999999999"],
    "set-gamma-neg": ["--set", "gamma=-0.5"], "set-nested-unknown": ["--set", "net_arch.x=3"],
    "set-batch-1": ["--set", "batch_size=1"], "set-nsteps-1": ["--set", "n_steps=1"],
    "out-devnull": ["--out", "/dev/null"],
}
METHOD_SETS = {  # every method's settings, through `run --set`
    "preset": ["ppo", "preset=nosuch"], "arch-0": ["ppo", "net_arch=[0]"], "lambda": ["ppo", "gae_lambda=1.5"],
    "clip-0": ["ppo", "clip_range=0"], "ent-neg": ["ppo", "ent_coef=-1"],
    "sac-starts": ["sac", "learning_starts=-1"], "sac-freq-0": ["sac", "train_freq=0"], "hac-H": ["hac", "H=-1"],
    "spirl-horizon": ["spirl", "horizon=0"], "scripted-ctrl": ["scripted", "controller=nosuch"],
    "bc-ppo-steps": ["bc-finetune", "ppo.n_steps=0", "--set", "rl=ppo"], "parrot-lr": ["parrot", "flow_lr=-1"],
    "her-goals": ["sac-her", "n_sampled_goal=-1"], "reskill-gamma": ["reskill-no-prior", "hl.gamma=2"],
    "reskill-gate": ["reskill", "gate_C=nan"], "reskill-beta": ["reskill", "skills.beta=-1"],
    "reskill-hl": ["reskill", "hl.nope=1"], "reskill-skills": ["reskill", "skills.z_dim=-1"],
    "reskill-bool": ["reskill", "rollout_steps=true"],
}
RUN_CASES = [{"id": f"run-{k}", "argv": _run(*v)} for k, v in RUN_FLAGS.items()] + [
    {"id": f"run-set-{k}", "argv": _run("--set", *kv, method=m)} for k, (m, *kv) in METHOD_SETS.items()] + [
    {"id": "run-method-unknown", "argv": ["run", "--method", "nosuch", "--task", "fetch-slippery-push", "--out", "r"]},
    {"id": "run-method-notclass", "argv": ["run", "--method", "os:path", "--task", "fetch-slippery-push"]},
    {"id": "run-method-nomodule", "argv": ["run", "--method", "nosuchmod:X", "--task", "fetch-slippery-push"]},
    {"id": "run-task-empty", "argv": ["run", "--method", "ppo", "--task", "", "--out", "r"]},
    {"id": "run-missing-method", "argv": ["run", "--task", "fetch-slippery-push"]},
    {"id": "run-no-demo-task", "argv": ["run", "--method", "reskill", "--task", "fetch-push-stock", "--quiet"]},
    {"id": "run-scripted-no-demos", "argv": ["run", "--method", "scripted", "--task", "fetch-reach-stock"]},
    {"id": "run-out-garbage-config", "files": {"r/config.json": "{not json"}, "argv": RUN},
    {"id": "run-checkpoint-empty", "checkpoint": b"", "argv": RUN},
    {"id": "run-checkpoint-garbage", "checkpoint": b"garbage" * 100, "argv": RUN},
    {"id": "run-cache-file", "files": {"c": "x"}, "env": {"RESKILL_BENCH_CACHE": "{S}/c"}, "argv": RUN},
]

COLLECT_FLAGS = {
    "episodes-neg": ["--episodes", "-1"], "episodes-str": ["--episodes", "abc"], "episodes-1e3": ["--episodes", "1e3"],
    "seed-2p33": ["--seed", str(2**33)], "seed-nan": ["--seed", "nan"],
    "workers-neg": ["--workers", "-1"], "workers-huge": ["--workers", "100000"], "workers-float": ["--workers", "1.5"],
    "noise-neg": ["--noise", "-0.1"], "noise-inf": ["--noise", "inf"], "noise-2": ["--noise", "2"],
    "period-nan": ["--noise-period", "nan"], "period-inf": ["--noise-period", "inf"],
    "end-unknown": ["--episode-end", "nosuch"], "out-empty": ["--out", ""], "out-devnull": ["--out", "/dev/null"],
    "cache-empty": ["--cache", ""],
}
COLLECT_CASES = [{"id": f"collect-{k}", "argv": COLLECT + v} for k, v in COLLECT_FLAGS.items()] + [
    {"id": "collect-episodes-missing", "argv": COLLECT[:-2]},
    {"id": "collect-task-unknown", "argv": ["collect", "nosuch", "--episodes", "2"]},
    {"id": "collect-out-garbage", "files": {"d.hdf5": "x" * 100}, "argv": COLLECT + ["--out", "d.hdf5"]},
    {"id": "collect-cache-under-file", "files": {"c": "x"}, "argv": COLLECT + ["--cache", "c/d"]},
]

TRAIN_FLAGS = {
    "set-epochs-0": ["--set", "epochs=0"], "set-epochs-neg": ["--set", "epochs=-1"],
    "set-zdim-str": ["--set", "z_dim=abc"], "set-zdim-1": ["--set", "z_dim=1"], "set-beta-neg": ["--set", "beta=-1"],
    "set-noeq": ["--set", "epochs"], "set-horizon-huge": ["--set", "horizon=99999999999"],
    "set-horizon-0": ["--set", "horizon=0"], "set-hidden-0": ["--set", "decoder_hidden=0"],
    "set-hidden-str": ["--set", "decoder_hidden=abc"], "set-batch-0": ["--set", "batch_size=0"],
    "set-val-1.5": ["--set", "val_fraction=1.5"], "set-kl-unknown": ["--set", "kl_reduction=nosuch"],
    "set-act-unknown": ["--set", "decoder_activation=nosuch"], "set-twice": ["--set", "epochs=2", "--set", "epochs=3"],
    "model-unknown": ["--model", "nosuch"], "threads-neg": ["--threads", "-5"], "threads-huge": ["--threads", "99999"],
    "out-empty": ["--out", ""],
}
TRAIN_CASES = [{"id": f"train-{k}", "argv": ["train-skills", DATA, *v]} for k, v in TRAIN_FLAGS.items()] + [
    {"id": "train-dir-no-data", "dirs": ["d"], "argv": ["train-skills", "d"]},
    {"id": "train-out-dir", "dirs": ["o"], "argv": ["train-skills", DATA, "--out", "o"]},
    {"id": "train-out-under-file", "files": {"f": "x"}, "argv": ["train-skills", DATA, "--out", "f/m.pt"]},
    {"id": "train-cache-file", "files": {"c": "x"}, "argv": ["train-skills", DATA, "--cache", "c"]},
    {"id": "train-foreign-h5", "h5": "f.hdf5", "argv": ["train-skills", "f.hdf5"]},
]

EVAL_FLAGS = {
    "samples-neg": ["--samples", "-1"], "samples-2p64": ["--samples", str(2**64)], "samples-str": ["--samples", "abc"],
    "threshold-neg": ["--threshold", "-1"], "threshold-nan": ["--threshold", "nan"],
    "threshold-11": ["--threshold", "11"], "seed-neg": ["--seed", "-1"], "spe-0": ["--skills-per-episode", "0"],
    "spe-neg": ["--skills-per-episode", "-1"], "fidelity-neg": ["--fidelity-episodes", "-1"],
    "fidelity-2p64": ["--fidelity-episodes", str(2**64)], "dataset-missing": ["--dataset", "nope.hdf5"],
    "out-empty": ["--out", ""], "out-devnull": ["--out", "/dev/null"], "task-empty": ["--task", ""],
}
EVAL_CASES = [{"id": f"eval-{k}", "argv": EVAL + v} for k, v in EVAL_FLAGS.items()] + [
    {"id": "eval-task-unknown", "argv": ["skills-eval", MODEL, "--task", "nosuch"]},
    {"id": "eval-task-dims", "argv": ["skills-eval", MODEL, "--task", "fetch-hook"]},
    {"id": "eval-model-dir", "dirs": ["md"], "argv": ["skills-eval", "md", "--task", "fetch-slippery-push"]},
    {"id": "eval-model-foreign", "torch": {"m.pt": {"a": 1}},
     "argv": ["skills-eval", "m.pt", "--task", "fetch-slippery-push"]},
]

MISC = {
    "bench-rounds-neg": ["bench", "env", "--rounds", "-1"], "bench-rounds-2p64": ["bench", "env", "--rounds", str(2**64)],
    "bench-seed-neg": ["bench", "env", "--seed", "-1"], "bench-seed-2p40": ["bench", "env", "--seed", str(2**40)],
    "bench-suite-unknown": ["bench", "env", "--suite", "nosuch"],
    "bench-steps-2p64": ["bench", "env", "--steps", str(2**64)], "bench-steps-str": ["bench", "env", "--steps", "abc"],
    "bench-task-empty": ["bench", "env", "--task", ""], "bench-what-unknown": ["bench", "nosuch"],
    "tasks-suite-empty": ["tasks", "--suite", ""], "tasks-role-empty": ["tasks", "--role", ""],
    "methods-flag": ["methods", "--nope"], "methods-extra": ["methods", "--json", "extra"], "no-verb": [],
    "report-missing": ["report", "nope"], "report-reps-0": ["report", "nope", "--reps", "0"],
    "report-reps-neg": ["report", "nope", "--reps", "-1"],
    "render-nothing": ["render"], "render-missing": ["render", "nope"],
    "render-no-task": ["render", "--method", "scripted"], "render-episodes-0": ["render", "nope", "--episodes", "0"],
    "render-size-0": ["render", "nope", "--size", "0"],
    "minari-missing": ["export-minari", "nope.hdf5", "--id", "x"],
    "minari-bad-id": ["export-minari", DATA, "--id", "../x"], "minari-no-id": ["export-minari", DATA],
}
MISC_CASES = [{"id": k, "argv": v} for k, v in MISC.items()] + [
    {"id": "report-dir-is-file", "files": {"d": "x"}, "argv": ["report", "d"]},
    {"id": "report-empty-dir", "dirs": ["d"], "argv": ["report", "d"]},
]

CASES = SWEEP_CASES + RUN_CASES + COLLECT_CASES + TRAIN_CASES + EVAL_CASES + MISC_CASES
assert len({c["id"] for c in CASES}) == len(CASES), "case ids must be unique"
