"""The PPO learner: GAE with truncation, acting, checkpoints, and that it actually learns."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch

from reskill_bench.agents.ppo import PPO, PPOConfig, RolloutBuffer, gaussian_log_prob


class PointReach:
    """2-d point reach: obs (position, goal - position), action = velocity x 0.1, reward -distance.

    Terminates when within 5 cm of the goal, truncates after 30 steps (so both end kinds occur).
    A random policy scores about -29; moving straight to the goal about -4.5.
    """

    horizon = 30

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def reset(self) -> np.ndarray:
        self.p = self.rng.uniform(-1, 1, 2)
        self.g = self.rng.uniform(-1, 1, 2)
        self.t = 0
        return self._obs()

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.p, self.g - self.p]).astype(np.float32)

    def step(self, a):
        self.p = self.p + 0.1 * np.clip(a, -1, 1)
        self.t += 1
        d = float(np.linalg.norm(self.g - self.p))
        return self._obs(), -d, d < 0.05, self.t >= self.horizon


def evaluate(agent: PPO, episodes: int = 50, seed: int = 123) -> float:
    env, returns = PointReach(seed), []
    for _ in range(episodes):
        obs, ret, done = env.reset(), 0.0, False
        while not done:
            a, _, _ = agent.act(obs, deterministic=True)
            obs, r, term, trunc = env.step(a)
            ret += r
            done = term or trunc
        returns.append(ret)
    return float(np.mean(returns))


def train(agent: PPO, steps: int, rollout: int = 1024, seed: int = 0) -> None:
    env = PointReach(seed)
    obs = env.reset()
    buf = RolloutBuffer(4, 2, rollout)
    for _ in range(steps):
        a, v, logp = agent.act(obs)
        nxt, r, term, trunc = env.step(a)
        boot = agent.value(nxt) if trunc and not term else 0.0
        buf.add(obs, a, logp, v, r, term, trunc, boot)
        obs = env.reset() if term or trunc else nxt
        if len(buf) == buf.capacity:
            agent.update(buf, agent.value(obs))
            buf.reset()


REACH_CONFIG = PPOConfig(hidden_sizes=(64, 64), activation="tanh", pi_lr=1e-3, vf_lr=1e-3, target_kl=None)


def test_ppo_solves_point_reach():
    """Within 20,000 steps PPO gets from the untrained policy's ~-29 to better than -8 (straight-line ~-4.5).
    A broken update (wrong sign, no advantage, frozen policy) stays near the untrained score."""
    torch.manual_seed(0)
    agent = PPO(4, 2, REACH_CONFIG, seed=0)
    before = evaluate(agent)
    train(agent, 20_000)
    after = evaluate(agent)
    assert before < -20, before
    assert after > -8.0, (before, after)


def test_gae_bootstraps_truncation_but_not_termination():
    gamma, lam = 0.9, 0.8
    buf = RolloutBuffer(1, 1, 4)
    # episode 1: two steps, truncated with V(s_final) = 10; episode 2: one step, terminated; then one open step
    buf.add([0], [0], 0.0, value=1.0, reward=1.0, terminated=False, truncated=False)
    buf.add([0], [0], 0.0, value=2.0, reward=0.0, terminated=False, truncated=True, bootstrap_value=10.0)
    buf.add([0], [0], 0.0, value=3.0, reward=5.0, terminated=True, truncated=False, bootstrap_value=99.0)
    buf.add([0], [0], 0.0, value=4.0, reward=1.0, terminated=False, truncated=False)
    adv, ret = buf.compute_gae(last_value=7.0, gamma=gamma, lam=lam)
    d1 = 0.0 + gamma * 10.0 - 2.0  # truncation: bootstrap from V(s_final)
    d0 = 1.0 + gamma * 2.0 - 1.0
    d2 = 5.0 - 3.0  # termination: no future, the given bootstrap is ignored
    d3 = 1.0 + gamma * 7.0 - 4.0  # open end: last_value
    expected = [d0 + gamma * lam * d1, d1, d2, d3]
    np.testing.assert_allclose(adv, expected, rtol=1e-6)
    np.testing.assert_allclose(ret, np.array(expected) + [1.0, 2.0, 3.0, 4.0], rtol=1e-6)


def test_act_matches_the_torch_distribution():
    """Acting uses a NumPy copy of the weights; its mean, value and log-prob equal the torch nets'."""
    for activation in ("relu", "tanh", "leaky_relu"):
        agent = PPO(5, 3, PPOConfig(hidden_sizes=(16, 16), activation=activation, log_std_init=-0.3), seed=1)
        obs = np.random.default_rng(0).normal(size=5).astype(np.float32)
        a, v, logp = agent.act(obs)
        with torch.no_grad():
            o = torch.from_numpy(obs).unsqueeze(0)
            mean, log_std = agent.ac.dist_params(o)
            ref_logp = gaussian_log_prob(torch.from_numpy(a).unsqueeze(0), mean, log_std)
            ref_v = agent.ac.value(o)
        assert logp == pytest.approx(float(ref_logp[0]), abs=1e-4)
        assert v == pytest.approx(float(ref_v[0]), abs=1e-5)
        a_det, _, _ = agent.act(obs, deterministic=True)
        np.testing.assert_allclose(a_det, mean[0].numpy(), atol=1e-5)


def test_log_std_bounds_and_early_stop():
    cfg = PPOConfig(hidden_sizes=(8,), log_std_init=-3.0, log_std_bounds=(math.log(0.2), 0.0), target_kl=1e-6,
                    epochs=5, minibatch_size=8)
    agent = PPO(2, 1, cfg, seed=0)
    assert agent._std[0] == pytest.approx(0.2)  # exp(-3) clamped up to the lower bound 0.2
    _, _, logp = agent.act(np.zeros(2, np.float32), deterministic=True)  # at the mean: only the normaliser
    assert logp == pytest.approx(-math.log(0.2) - 0.5 * math.log(2 * math.pi), abs=1e-5)
    buf = RolloutBuffer(2, 1, 64)
    rng = np.random.default_rng(0)
    for i in range(64):
        o = rng.normal(size=2).astype(np.float32)
        a, v, lp = agent.act(o)
        buf.add(o, a, lp, v, float(o[0] > 0), False, i % 16 == 15, 0.0)
    stats = agent.update(buf, 0.0)
    assert stats["early_stop"] == 1.0 and stats["pi_epochs"] < cfg.epochs


def test_state_dict_round_trip_continues_identically():
    a = PPO(4, 2, REACH_CONFIG, seed=3)
    train(a, 1500, rollout=512)
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    b = PPO(4, 2, REACH_CONFIG, seed=99)
    b.load_state_dict(torch.load(blob, weights_only=True))
    obs = np.ones(4, np.float32)
    (act_a, v_a, lp_a), (act_b, v_b, lp_b) = a.act(obs), b.act(obs)
    assert np.array_equal(act_a, act_b) and (v_a, lp_a) == (v_b, lp_b)  # same weights, same generator state
    train(a, 1100, rollout=512, seed=5)
    train(b, 1100, rollout=512, seed=5)
    for pa, pb in zip(a.ac.parameters(), b.ac.parameters()):
        assert torch.equal(pa, pb)
    with pytest.raises(ValueError, match="dims"):
        PPO(3, 2, REACH_CONFIG, seed=0).load_state_dict(a.state_dict())
