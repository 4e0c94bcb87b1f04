"""ppo, sac-her and bc-finetune: build, train a few hundred steps on a downstream task, checkpoint and resume;
PPO evaluates on the spec's grid yet trains as stock SB3 PPO does; HER's buffer survives a checkpoint; BC's
loss falls and its weights are what the fine-tuned actor starts from."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
import torch

from reskill_bench.errors import UserError
from reskill_bench.methods import ArtifactSettings, get_method
from reskill_bench.runner import TrialConfig, resolve_artifacts, run_trial
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

TINY = ArtifactSettings(dataset_episodes=24, dataset_workers=1, skill_epochs=5)
HER_FAST = {"learning_starts": 100, "batch_size": 64, "buffer_size": 5000, "net_arch": [32, 32]}


def metric_steps(path) -> list[int]:
    with open(path) as f:
        return [int(r["env_steps"]) for r in csv.DictReader(f)]


def interrupted_then_resumed(trial: TrialConfig, out, store, capsys) -> dict:
    """Run ``trial``, 'kill' it at its third evaluation (after the checkpoint of the second), run it again."""
    seen = {"n": 0}

    def stop(row):
        seen["n"] += 1
        if seen["n"] == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_trial(trial, out, store=store, progress=False, on_eval=stop)
    summary = run_trial(trial, out, store=store, progress=False)
    assert f"resuming at {trial.eval_every} env steps" in capsys.readouterr().err
    assert summary["status"] == "complete" and summary["env_steps"] >= trial.env_steps
    return summary


def roundtrip(state: dict) -> dict:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


# -- ppo ---------------------------------------------------------------------------------------------
PPO_FAST = {"n_steps": 64, "batch_size": 32, "n_epochs": 2, "net_arch": [16, 16]}


def test_ppo_stops_on_the_grid_and_trains_as_in_whole_rollouts():
    """learn(n) stops after exactly n env steps, mid-rollout; the next call fills that rollout on. So its
    updates, and its weights, are those of stock SB3 PPO trained in one go, evaluations in between or not."""
    from dataclasses import asdict

    from stable_baselines3 import PPO

    from reskill_bench.baselines.sb3 import FlatGoalObs, SB3Agent
    from reskill_bench.runner import evaluate

    task, method = get_task("fetch-slippery-push"), get_method("ppo")
    cfg = method.make_config(PPO_FAST)
    grid = method.build_agent(task, cfg, 0, {}, task.make)
    steps = []
    for n in (100, 100, 56):  # 100 = one rollout of 64 and 36 steps of the next
        grid.learn(n)
        steps.append(grid.env_steps)
        evaluate(grid, task.make(), 1)
    assert steps == [100, 200, 256]
    kw = asdict(cfg)
    arch = kw.pop("net_arch")
    stock = SB3Agent(PPO("MlpPolicy", FlatGoalObs(task.make()), seed=0, device="cpu", verbose=0,
                         policy_kwargs={"net_arch": arch, "activation_fn": torch.nn.ReLU}, **kw), "ppo")
    stock.learn(256)
    assert grid.model._n_updates == stock.model._n_updates == 4 * PPO_FAST["n_epochs"]
    a, b = grid.model.policy.state_dict(), stock.model.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a) and grid.metrics() == stock.metrics()


def test_ppo_checkpoint_keeps_the_partial_rollout():
    task, method = get_task("fetch-slippery-push"), get_method("ppo")
    cfg = method.make_config(PPO_FAST)
    a = method.build_agent(task, cfg, 0, {}, task.make)
    a.learn(100)
    b = method.build_agent(task, cfg, 0, {}, task.make)
    b.load_state_dict(roundtrip(a.state_dict()))
    ra, rb = a.model.rollout_buffer, b.model.rollout_buffer
    assert rb.pos == ra.pos == 36 and not rb.full
    for k in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs"):
        np.testing.assert_array_equal(getattr(rb, k)[:36], getattr(ra, k)[:36])
    b.learn(28)  # completes the second rollout: its update falls at 128 env steps, as without the resume
    assert b.env_steps == 128 and b.model._n_updates == 2 * PPO_FAST["n_epochs"]
    old = {k: v for k, v in a.state_dict().items() if k != "rollout"}  # a checkpoint from before GridPPO
    c = method.build_agent(task, cfg, 0, {}, task.make)
    c.load_state_dict(roundtrip(old))
    assert c.model.rollout_buffer.pos == 0 and c.env_steps == 100


def test_ppo_evaluates_at_the_specs_grid(tmp_path):
    t = TrialConfig(task="fetch-slippery-push", method="ppo", env_steps=250, eval_every=100, eval_episodes=1,
                    settings=PPO_FAST)
    summary = run_trial(t, tmp_path / "run", progress=False)
    assert summary["env_steps"] == 250 and metric_steps(tmp_path / "run" / "metrics.csv") == [0, 100, 200, 250]


# -- sac-her -----------------------------------------------------------------------------------------
def test_sac_her_runs_checkpoints_and_resumes(tmp_path, capsys):
    t = TrialConfig(task="fetch-slippery-push", method="sac-her", env_steps=300, eval_every=100, eval_episodes=2,
                    settings=HER_FAST)
    interrupted_then_resumed(t, tmp_path / "run", ArtifactStore(tmp_path / "store"), capsys)
    assert metric_steps(tmp_path / "run" / "metrics.csv") == [0, 100, 200, 300]


def test_sac_her_buffer_survives_a_checkpoint():
    task, method = get_task("fetch-slippery-push"), get_method("sac-her")
    cfg = method.make_config(HER_FAST)
    a = method.build_agent(task, cfg, 0, {}, task.make)
    a.learn(130)  # two full episodes and a partial third
    b = method.build_agent(task, cfg, 0, {}, task.make)
    b.load_state_dict(roundtrip(a.state_dict()))
    ba, bb = a.model.replay_buffer, b.model.replay_buffer
    assert bb.pos == ba.pos == 130
    for k in ("observation", "achieved_goal", "desired_goal"):
        np.testing.assert_array_equal(bb.observations[k][:130], ba.observations[k][:130])
    np.testing.assert_array_equal(bb.actions[:130], ba.actions[:130])
    # the two finished episodes keep their lengths; the interrupted one is closed (and so can be sampled)
    assert list(bb.ep_length[:100, 0]) == [50] * 100 and list(bb.ep_length[100:130, 0]) == [30] * 30
    assert (bb._current_ep_start == 130).all()
    obs = task.make().reset(seed=3)[0]
    np.testing.assert_allclose(b.act(obs), a.act(obs), atol=1e-6)
    b.learn(100)
    assert b.env_steps == 230
    with pytest.raises(ValueError, match="HER"):
        b.load_state_dict({k: v for k, v in a.state_dict().items() if k != "her_buffer"})


# -- bc-finetune -------------------------------------------------------------------------------------
def test_bc_loss_falls(tmp_path):
    from reskill_bench.baselines.bc_finetune import BCConfig, train_bc
    from reskill_bench.data.collect import collect_dataset
    from reskill_bench.data.dataset import load_dataset

    ds = load_dataset(collect_dataset("fetch-place-multigoal", 24, workers=1, store=ArtifactStore(tmp_path / "s"),
                                      progress=False))
    _, hist = train_bc(ds, [64, 64], True, BCConfig(epochs=15))
    assert hist[0]["epoch"] == 0 and len(hist) == 16
    assert hist[-1]["train_mse"] < 0.8 * hist[0]["train_mse"]


def test_bc_epochs_are_bcs_own_not_the_profiles_skill_epochs():
    # The profile's skill_epochs (8 in `default`) suits the skill model; imposed on BC it left the clone at
    # 0.17 of its demonstration task against 0.48 at 40 epochs (docs/methods.md).
    from reskill_bench.methods import ARTIFACT_PROFILES

    task, m = get_task("fetch-slippery-push"), get_method("bc-finetune")
    default = ARTIFACT_PROFILES["default"]
    assert default.skill_epochs == 8
    for over, epochs in [({}, 40), ({"bc_epochs": 3}, 3)]:
        cfg = m.make_config(over)
        assert m.bc_config(cfg, default).epochs == epochs
        assert m.artifacts(task, cfg, default)["bc_policy"].params["bc"]["epochs"] == epochs


@pytest.mark.parametrize("rl,rl_fast", [
    ("sac", {"sac.learning_starts": 100, "sac.batch_size": 64, "sac.buffer_size": 5000}),
    ("ppo", {"ppo.n_steps": 128, "ppo.batch_size": 64, "ppo.n_epochs": 2}),
])
def test_bc_finetune_runs_checkpoints_and_resumes(tmp_path, capsys, rl, rl_fast):
    store = ArtifactStore(tmp_path / "store")
    settings = {"rl": rl, "net_arch": [32, 32], **rl_fast}
    t = TrialConfig(task="fetch-slippery-push", method="bc-finetune", env_steps=384, eval_every=128,
                    eval_episodes=2, settings=settings, artifacts=TINY)
    summary = interrupted_then_resumed(t, tmp_path / "run", store, capsys)
    assert len(store.list("bc-policy")) == 1 and len(store.list("dataset")) == 1
    assert set(summary["artifacts"]) >= {"dataset", "bc_policy"}
    assert metric_steps(tmp_path / "run" / "metrics.csv")[:3] == [0, 128, 256]


@pytest.mark.parametrize("task_name", ["fetch-slippery-push", "fetch-pyramid-stack"])
def test_fine_tuned_actor_starts_as_the_bc_policy(tmp_path, task_name):
    from reskill_bench.baselines.bc_finetune import load_bc_policy

    task, method = get_task(task_name), get_method("bc-finetune")
    store = ArtifactStore(tmp_path / "store")
    for rl in ("sac", "ppo"):
        cfg = method.make_config({"rl": rl, "net_arch": [32, 32]})
        arts = resolve_artifacts(method.artifacts(task, cfg, TINY), store)
        agent = method.build_agent(task, cfg, 0, arts, task.make)
        bc = load_bc_policy(arts["bc_policy"])
        env = task.make()
        obs = env.reset(seed=5)[0]
        s = torch.as_tensor(env.unwrapped.skill_state(obs), dtype=torch.float32)
        assert s.shape[0] == task.skill_state_dim == bc.obs_dim  # pyramid-stack: 40-d obs projected to 28
        expect = bc(s[None])[0].detach().numpy()
        np.testing.assert_allclose(agent.act(obs), np.clip(expect, -1, 1), atol=1e-5)
    # one BC artifact per output nonlinearity (tanh for SAC, linear for PPO), shared across tasks
    assert len(store.list("bc-policy")) == 2


def test_bc_finetune_settings_are_validated():
    m = get_method("bc-finetune")
    assert m.make_config({"rl": "ppo", "ppo.n_steps": 64}).rl_config.n_steps == 64
    for bad, msg in [({"rl": "td3"}, "unknown rl"), ({"sac.batch_sise": 3}, "did you mean sac.batch_size"),
                     ({"ppo.n_steps": 64}, "rl=sac"), ({"bc_epoch": 3}, "did you mean 'bc_epochs'"),
                     ({"sac.net_arch": [8]}, "set net_arch")]:
        with pytest.raises(UserError, match=msg):
            m.make_config(bad)
