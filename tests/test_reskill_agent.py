"""The ReSkill agent on fetch-slippery-push: gate schedule, what the residual sees and does, the ablations,
resume and seeding. Uses a small random skill model (tests/skill_doubles.py) and, once, the real class."""

from __future__ import annotations

import dataclasses
import io
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from skill_doubles import TinySkillModel

from reskill_bench.agents.base import Agent
from reskill_bench.agents.ppo import PPOConfig
from reskill_bench.reskill.agent import ReSkillAgent
from reskill_bench.reskill.config import (
    METHOD_OVERRIDES, PAPER, RELEASED, ReSkillConfig, gate_weight, get_reskill_config,
)
from reskill_bench.settings import apply_settings
from reskill_bench.errors import UserError
from reskill_bench.tasks import get_task

TASK = get_task("fetch-slippery-push")
SMALL = dict(hidden_sizes=(32, 32), epochs=2)


def small_config(**kw) -> ReSkillConfig:
    """Paper config with small nets, a short warm-up and short rollouts, so a few hundred steps cover it all."""
    base = dataclasses.replace(PAPER, warmup_steps=60, gate_C=50.0, gate_k=0.05, rollout_steps=100,
                               hl=dataclasses.replace(PAPER.hl, **SMALL), res=dataclasses.replace(PAPER.res, **SMALL),
                               meaningful_steps=200)
    return dataclasses.replace(base, **kw)


class Recorder(gym.Wrapper):
    """Records every observation the agent acted on, every executed action and the object's positions."""

    def __init__(self, env):
        super().__init__(env)
        self.obs, self.actions, self.resets, self.object = [], [], [], []

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.resets.append(len(self.actions))
        self.obs.append(obs)
        self.object.append([self.env.unwrapped.object_position("object0")])
        return obs, info

    def step(self, action):
        self.actions.append(np.array(action, copy=True))
        out = self.env.step(action)
        self.obs.append(out[0])
        self.object[-1].append(self.env.unwrapped.object_position("object0"))
        return out


def recording_agent(config, seed=0, model=None):
    envs = []

    def env_fn():
        envs.append(Recorder(TASK.make()))
        return envs[-1]

    agent = ReSkillAgent(env_fn, model or TinySkillModel(), config, seed)
    return agent, envs[0]


def acted_obs(rec: Recorder) -> list[dict]:
    """The observation each executed action was chosen on (the obs after a final step is replaced by reset)."""
    out, i = [], 0
    ends = set(rec.resets[1:])
    for t in range(len(rec.actions)):
        out.append(rec.obs[i])
        i += 1
        if t + 1 in ends:
            i += 1  # skip the episode's final obs: the next action is chosen on the reset obs
    return out


# -------------------------------------------------------------------------------------------------
def test_gate_schedule():
    cfg = dataclasses.replace(PAPER)  # warm-up 20,000; C = 10,000; k = 3e-4
    assert gate_weight(0, cfg) == 0.0 and gate_weight(19_999, cfg) == 0.0
    assert gate_weight(20_000, cfg) == pytest.approx(1 / (1 + math.exp(3.0)))  # x = 0: w(0) = sigmoid(-kC)
    assert gate_weight(30_000, cfg) == pytest.approx(0.5)
    assert gate_weight(30_000 + round(math.log(3) / 3e-4), cfg) == pytest.approx(0.75, abs=1e-4)
    assert gate_weight(10**7, cfg) == pytest.approx(1.0)
    assert gate_weight(10**6, dataclasses.replace(cfg, residual=False)) == 0.0
    # released code: no warm-up, logistic over total steps with C = 18,000, k = 0.001
    assert gate_weight(0, RELEASED) == pytest.approx(1 / (1 + math.exp(18.0)))
    assert gate_weight(18_000, RELEASED) == pytest.approx(0.5)
    pyr = get_reskill_config("released", task="fetch-pyramid-stack")
    assert (pyr.gate_C, pyr.gate_k) == (45_000.0, 1.25e-4)
    assert get_reskill_config("released", task="fetch-slippery-push").gate_C == 18_000.0


def test_configs_and_overrides():
    assert (PAPER.hl.clip_ratio, PAPER.hl.gamma, PAPER.hl.pi_lr, PAPER.hl.minibatch_size) == (0.2, 0.99, 3e-4, 64)
    assert PAPER.res.hidden_sizes == (256, 256) and PAPER.res.activation == "relu"
    assert (RELEASED.hl.hidden_sizes, RELEASED.hl.activation, RELEASED.hl.clip_ratio) == ((64, 64), "tanh", 0.3)
    assert (RELEASED.hl.gae_lambda, RELEASED.hl.pi_lr, RELEASED.hl.vf_lr) == (0.97, 1e-4, 1e-3)
    assert np.exp(RELEASED.hl.log_std_bounds).tolist() == pytest.approx([0.2, 1.0])
    cfg = get_reskill_config("paper", overrides={"hl.clip_ratio": "0.3", "prior": "none",
                                                 "res.target_kl": "none", "res.hidden_sizes": "64,64"})
    assert (cfg.residual, cfg.hl.clip_ratio, cfg.prior, cfg.res.target_kl, cfg.res.hidden_sizes) == \
        (True, 0.3, "none", None, (64, 64))
    assert apply_settings("reskill", ReSkillConfig, {}, base=dataclasses.asdict(cfg)) == cfg
    # Without a residual its settings are fixed, so they cannot change the ablation's config (or trial hash).
    plain = get_reskill_config("paper", overrides={"residual": "false"})
    tuned = get_reskill_config("paper", overrides={"residual": "false", "res.hidden_sizes": "64,64",
                                                   "res.log_std_init": "-1", "res_time_limit": "bootstrap"})
    assert plain == tuned and plain.res == PPOConfig() and plain.hl == PAPER.hl
    assert get_reskill_config(overrides=METHOD_OVERRIDES["reskill-no-residual"]).residual is False
    assert get_reskill_config(overrides=METHOD_OVERRIDES["reskill-no-prior"]).prior == "none"
    with pytest.raises(UserError, match="hl.clip_ratio"):
        get_reskill_config(overrides={"hl.clip_ration": "0.3"})
    with pytest.raises(UserError, match="prior"):
        get_reskill_config(overrides={"prior": "gaussian"})
    with pytest.raises(UserError, match="warmup_steps"):
        get_reskill_config(overrides={"warmup_steps": "many"})
    with pytest.raises(UserError, match="unknown reskill config"):
        get_reskill_config("papr")


def test_residual_input_and_executed_action():
    """Every residual transition's input is (normalised s_t ++ z ++ a'_t), z = f^-1(g; s_0) of the skill's
    high-level action; the env executes clip(a'_t + w_t da_t); warm-up steps execute a'_t unchanged."""
    cfg = small_config(rollout_steps=10_000)  # no update within the run: the buffers keep every transition
    agent, rec = recording_agent(cfg)
    assert isinstance(agent, Agent)
    n = 150
    agent.learn(n)
    model = agent.skill_model
    obs = acted_obs(rec)
    states = [agent.skill_state(o) for o in obs]
    g = agent.hl_buffer.actions[:len(agent.hl_buffer)]
    assert len(agent.hl_buffer) == n // 10  # 50-step episodes = 5 whole skills each
    X, DA = agent.res_buffer.obs[:len(agent.res_buffer)], agent.res_buffer.actions[:len(agent.res_buffer)]
    assert len(X) == n - cfg.warmup_steps  # the residual neither acts nor stores during the warm-up
    ds, dz = agent.ds, agent.dz
    with torch.no_grad():
        for t in range(n):
            k = t // 10
            s0 = torch.from_numpy(states[10 * k]).unsqueeze(0)
            z = model.prior_to_z(torch.from_numpy(g[k]).unsqueeze(0), s0)[0].numpy()
            a_dec = model.decode(torch.from_numpy(z).unsqueeze(0), torch.from_numpy(states[t]).unsqueeze(0))[0].numpy()
            if t < cfg.warmup_steps:
                np.testing.assert_array_equal(rec.actions[t], a_dec)
                continue
            x = X[t - cfg.warmup_steps]
            np.testing.assert_array_equal(x[:ds], agent.normalize_state(states[t]))
            c = cfg.residual_z_clip  # the residual sees z clipped (the decoder gets it unclipped)
            np.testing.assert_allclose(x[ds:ds + dz], np.clip(z, -c, c), atol=1e-6)
            np.testing.assert_allclose(x[ds + dz:], a_dec, atol=1e-6)
            w = gate_weight(t, cfg)
            assert 0.0 < w < 1.0
            np.testing.assert_allclose(rec.actions[t], np.clip(x[ds + dz:] + w * DA[t - cfg.warmup_steps], -1, 1),
                                       atol=1e-6)
    # the model's normaliser, not running stats, feeds the policies
    np.testing.assert_allclose(agent.normalize_state(states[0]),
                               np.clip(model.normalize(torch.from_numpy(states[0])).numpy(), -10, 10), atol=1e-6)


def test_no_residual_executes_the_skill_actions_exactly():
    """residual: false executes a' = decode(f^-1(g; s_0), s_t) bit for bit, past the warm-up too."""
    cfg = small_config(residual=False, rollout_steps=10_000)
    agent, rec = recording_agent(cfg)
    n = 150
    agent.learn(n)
    assert len(agent.res_buffer) == 0 and agent.metrics()["gate_weight"] == 0.0
    obs, g, model = acted_obs(rec), agent.hl_buffer.actions, agent.skill_model
    with torch.no_grad():
        for t in range(n):
            s0 = torch.from_numpy(agent.skill_state(obs[10 * (t // 10)])).unsqueeze(0)
            z = model.prior_to_z(torch.from_numpy(g[t // 10]).unsqueeze(0), s0)[0].numpy().astype(np.float32)
            s = torch.from_numpy(agent.skill_state(obs[t])).unsqueeze(0)
            np.testing.assert_array_equal(rec.actions[t], model.decode(torch.from_numpy(z).unsqueeze(0), s)[0].numpy())


def test_no_residual_never_trains_the_residual():
    agent = ReSkillAgent(TASK.make, TinySkillModel(), small_config(residual=False), seed=0)
    res_before = [p.clone() for p in agent.res.ac.parameters()]
    agent.learn(250)  # past the warm-up and two updates
    m = agent.metrics()
    assert m["updates"] == 2 and m["gate_weight"] == 0.0 and "res/pi_loss" not in m and "hl/pi_loss" in m
    assert all(torch.equal(a, b) for a, b in zip(res_before, agent.res.ac.parameters()))


def test_no_prior_high_level_acts_in_z():
    cfg = small_config(prior="none", rollout_steps=10_000)
    model = TinySkillModel()
    calls = []
    original = model.prior_to_z
    model.prior_to_z = lambda g, s0: calls.append(1) or original(g, s0)
    agent, _ = recording_agent(cfg, model=model)
    agent.learn(120)
    assert not calls  # the flow is never used
    X, g = agent.res_buffer.obs, agent.hl_buffer.actions
    for i in range(len(agent.res_buffer)):
        t = cfg.warmup_steps + i
        np.testing.assert_array_equal(X[i][agent.ds:agent.ds + agent.dz], g[t // 10])


def _snapshot(agent) -> dict:
    m = {k: v for k, v in agent.metrics().items() if k != "steps_per_s"}
    params = [p.detach().clone() for net in (agent.hl.ac, agent.res.ac) for p in net.parameters()]
    return {"metrics": m, "params": params, "hl": agent.hl_buffer.state_dict(), "res": agent.res_buffer.state_dict(),
            "obs": agent._obs["observation"].copy()}


def _assert_same(a: dict, b: dict) -> None:
    assert a["metrics"].keys() == b["metrics"].keys()
    for k in a["metrics"]:
        va, vb = a["metrics"][k], b["metrics"][k]
        assert (math.isnan(va) and math.isnan(vb)) or va == vb, k
    assert all(torch.equal(x, y) for x, y in zip(a["params"], b["params"]))
    for key in ("hl", "res"):
        assert a[key]["size"] == b[key]["size"]
        assert all(torch.equal(a[key][f], b[key][f]) for f in a[key] if f != "size")
    np.testing.assert_array_equal(a["obs"], b["obs"])


def test_resume_continues_identically():
    """learn(a); save; load into a fresh agent; learn(b) == learn(a + b), with a mid-episode, mid-skill,
    mid-rollout cut, through torch.save / torch.load(weights_only=True)."""
    cfg = small_config()
    a_steps, b_steps = 137, 190
    full = ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=3)
    full.learn(a_steps + b_steps)

    first = ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=3)
    first.learn(a_steps)
    blob = io.BytesIO()
    torch.save(first.state_dict(), blob)
    blob.seek(0)
    resumed = ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=3)
    resumed.load_state_dict(torch.load(blob, weights_only=True))
    resumed.learn(b_steps)
    assert full.updates >= 2 and full.env_steps == resumed.env_steps == a_steps + b_steps
    _assert_same(_snapshot(full), _snapshot(resumed))

    # learn(a); learn(b) in one agent is the same as well (the runner interleaves evaluations this way)
    split = ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=3)
    split.learn(a_steps)
    split.reset_episode()
    split.act(split._obs)  # evaluation acting must not disturb training
    split.learn(b_steps)
    _assert_same(_snapshot(full), _snapshot(split))


def test_load_state_dict_rejects_mismatches():
    cfg = small_config()
    agent = ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=0)
    agent.learn(30)
    state = agent.state_dict()
    with pytest.raises(ValueError, match="different config"):
        ReSkillAgent(TASK.make, TinySkillModel(), small_config(gate_C=1.0), seed=0).load_state_dict(state)
    with pytest.raises(ValueError, match="seed"):
        ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=1).load_state_dict(state)
    bad = dict(state, episode=dict(state["episode"], actions=state["episode"]["actions"] * 0.5))
    with pytest.raises(ValueError, match="not deterministic"):
        ReSkillAgent(TASK.make, TinySkillModel(), cfg, seed=0).load_state_dict(bad)
    with pytest.raises(ValueError, match="not a ReSkill agent state"):
        agent.load_state_dict({"format": "something else"})


def test_same_seed_same_run_and_meaningful_ratio():
    cfg = small_config()
    runs = []
    for seed in (5, 5, 6):
        agent, rec = recording_agent(cfg, seed=seed)
        agent.learn(260)
        runs.append((agent, rec, _snapshot(agent)))
    _assert_same(runs[0][2], runs[1][2])
    assert not all(torch.equal(x, y) for x, y in zip(runs[0][2]["params"], runs[2][2]["params"]))
    # the meaningful-skill ratio against an independent count from the recorded object positions
    from reskill_bench.reskill.meaningful import meaningful

    agent, rec, _ = runs[0]
    hits = total = offset = 0
    for ep in rec.object:  # positions at reset and after each step of every episode
        pos = np.asarray(ep)
        for start in range(0, len(pos) - 1, 10):
            if offset + start >= cfg.meaningful_steps:
                break
            total += 1
            hits += int(meaningful(pos[start:start + 11], cfg.meaningful_threshold))
        offset += len(pos) - 1
    m = agent.metrics()
    assert m["meaningful_skills_counted"] == total == 20
    assert m["meaningful_skill_ratio"] == pytest.approx(hits / total)


def test_running_normaliser_without_a_model_normaliser():
    cfg = small_config()
    agent = ReSkillAgent(TASK.make, TinySkillModel(with_normalizer=False), cfg, seed=0)
    assert agent._norm_kind == "running"
    agent.learn(120)
    assert agent._rms.count > 100
    again = ReSkillAgent(TASK.make, TinySkillModel(with_normalizer=False), cfg, seed=0)
    again.learn(60)
    blob = io.BytesIO()
    torch.save(again.state_dict(), blob)
    blob.seek(0)
    resumed = ReSkillAgent(TASK.make, TinySkillModel(with_normalizer=False), cfg, seed=0)
    resumed.load_state_dict(torch.load(blob, weights_only=True))
    resumed.learn(60)
    _assert_same(_snapshot(agent), _snapshot(resumed))


@pytest.mark.parametrize("preset", ["paper", "released"])
def test_with_the_real_skill_model_class(preset):
    from reskill_bench.reskill.skill_config import get_config
    from reskill_bench.reskill.model import SkillModel

    torch.manual_seed(0)
    model = SkillModel(get_config(preset), state_dim=TASK.skill_state_dim, action_dim=TASK.action_dim)
    with torch.no_grad():  # non-trivial normaliser and BatchNorm statistics, as after training
        model.state_mean.copy_(torch.randn(TASK.skill_state_dim) * 0.3 + 0.5)
        model.state_std.copy_(torch.rand(TASK.skill_state_dim) + 0.2)
        for layer in model.decoder:
            if isinstance(layer, torch.nn.BatchNorm1d):
                layer.running_mean.normal_()
                layer.running_var.uniform_(0.5, 2.0)
    agent = ReSkillAgent(TASK.make, model, small_config(), seed=0)
    assert agent._norm_kind == "model"
    # the NumPy copies of normalise/decode and the flow's inverse are in use and agree with the model
    assert agent._np_normalize is not None and agent._np_decode is not None and agent._np_prior_to_z is not None
    rng = np.random.default_rng(0)
    for _ in range(5):
        z, s = rng.normal(size=4).astype(np.float32), rng.normal(size=28).astype(np.float32) + 0.5
        with torch.no_grad():
            ref = model.decode(torch.from_numpy(z)[None], torch.from_numpy(s)[None])[0].numpy()
            ref_n = model.normalize(torch.from_numpy(s)).numpy()
            ref_z = model.prior_to_z(torch.from_numpy(z)[None], torch.from_numpy(s)[None])[0].numpy()
        np.testing.assert_allclose(agent._decode(z, s), ref, atol=1e-6)
        np.testing.assert_allclose(agent._to_z(z, s), ref_z, atol=1e-5)
        np.testing.assert_allclose(agent.normalize_state(s), np.clip(ref_n, -10, 10), atol=1e-5)
    agent.learn(220)
    m = agent.metrics()
    assert m["updates"] == 2 and 0 < m["gate_weight"] < 1 and not math.isnan(m["res/vf_loss"])
    env = TASK.make()
    obs, _ = env.reset(seed=1)
    agent.reset_episode()
    a1 = agent.act(obs)
    agent.reset_episode()
    assert np.array_equal(a1, agent.act(obs)) and a1.shape == (4,) and np.all(np.abs(a1) <= 1)


@pytest.mark.parametrize("level_limit", ["finite", "bootstrap"])
def test_value_targets_stay_bounded_while_the_residual_trains(level_limit):
    """With the finite-horizon objective no value target can exceed the task's largest return (50); the
    released bootstrapping stays within the discounted bound 1 / (1 - gamma). Both with the residual learning
    (several updates past the warm-up) and its inputs clipped."""
    cfg = small_config(warmup_steps=100, rollout_steps=200, hl_time_limit=level_limit, res_time_limit=level_limit)
    agent = ReSkillAgent(lambda: TASK.make(), TinySkillModel(), cfg, seed=3)
    agent.learn(1600)
    m = agent.metrics()
    assert agent.updates >= 7 and "res/return_target_peak" in m and "hl/return_target_peak" in m
    for level, per_step in (("hl", 10.0), ("res", 1.0)):  # a skill's reward is at most H = 10
        gamma = getattr(cfg, level).gamma
        bound = TASK.horizon if level_limit == "finite" else per_step / (1.0 - gamma)
        # lambda-returns mix in value estimates, so a target may dip a little below 0; never far past a bound
        assert -0.05 * bound < m[f"{level}/return_target_min"] and m[f"{level}/return_target_peak"] <= bound + 1e-6
        assert math.isfinite(m[f"{level}/vf_loss"]) and m[f"{level}/vf_loss"] < bound ** 2


def test_finite_horizon_ends_both_levels_returns_at_the_time_limit():
    cfg = small_config(rollout_steps=10_000)
    agent = ReSkillAgent(lambda: TASK.make(), TinySkillModel(), cfg, seed=0)
    agent.learn(100)  # two whole episodes
    n = len(agent.hl_buffer)
    ends = agent.hl_buffer.dones[:n] > 0
    assert ends.sum() == 2 and np.all(agent.hl_buffer.bootstrap[:n][ends] == 0.0)
    cfg_b = small_config(rollout_steps=10_000, hl_time_limit="bootstrap")
    agent_b = ReSkillAgent(lambda: TASK.make(), TinySkillModel(), cfg_b, seed=0)
    agent_b.learn(100)
    ends_b = agent_b.hl_buffer.dones[:n] > 0
    assert np.all(agent_b.hl_buffer.bootstrap[:n][ends_b] != 0.0)  # V(s_T) of the cut state
