"""HAC: hindsight action and hindsight goal transitions (a hand-made episode), subgoal-testing penalties,
the bounded critic, exact resumability of learn(), and a short run through run_trial with checkpoint + resume."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
import torch

from reskill_bench.baselines.hac import (auto_H, high_level_transitions, hindsight_goal_indices,
                                         low_level_transitions, penalty_transition)
from reskill_bench.methods import get_method
from reskill_bench.runner import TrialConfig, run_trial
from reskill_bench.store import ArtifactStore
from reskill_bench.tasks import get_task

FAST = {"batch_size": 64, "updates_per_episode": 4, "buffer_size": 20_000}


def make_agent(**settings):
    task, method = get_task("fetch-slippery-push"), get_method("hac")
    return method.build_agent(task, method.make_config({**FAST, **settings}), 0, {}, task.make)


def obs_with(sub: list[float], n: int = 25) -> np.ndarray:
    o = np.zeros(n, np.float32)
    o[:6] = sub
    return o


def test_H_follows_the_horizon():
    assert auto_H(50) == 8 and auto_H(100) == 10 and auto_H(49) == 7
    assert make_agent().H == 8 and make_agent(H=7).H == 7


def test_low_level_hindsight_goals_and_rewards():
    # three steps; the gripper moves 10 cm per step in x, the object stays; the subgoal is never reached
    reached = np.array([[0.1 * (t + 1), 0, 0, 1, 1, 1] for t in range(3)], np.float32)
    obs = np.stack([obs_with([0.1 * t, 0, 0, 1, 1, 1]) for t in range(3)])
    nxt = np.stack([obs_with(r) for r in reached])
    acts = np.arange(12, dtype=np.float32).reshape(3, 4)
    subgoal = np.array([5, 5, 5, 5, 5, 5], np.float32)
    rows = low_level_transitions(obs, acts, nxt, subgoal, 0.05, 3, np.random.default_rng(7))
    assert len(rows) == 3 * 4
    expect_idx = [hindsight_goal_indices(t, 3, 3, r) for r in [np.random.default_rng(7)] for t in range(3)]
    for t in range(3):
        block = rows[4 * t:4 * t + 4]
        orig, her = block[0], block[1:]
        np.testing.assert_array_equal(orig["goal"], subgoal)
        assert orig["reward"] == -1.0 and orig["done"] == 0.0
        np.testing.assert_array_equal(orig["action"], acts[t])
        np.testing.assert_array_equal(orig["next_obs"], nxt[t])
        # replay goals: the attempt's final state first, then states reached at t or later
        np.testing.assert_array_equal(her[0]["goal"], reached[2])
        for row, i in zip(her, expect_idx[t]):
            assert i >= t
            np.testing.assert_array_equal(row["goal"], reached[i])
            hit = i == t  # only the state reached at this very step is within 5 cm of itself
            assert row["reward"] == (0.0 if hit else -1.0) and row["done"] == float(hit)
    # the last step relabelled with the final state: reward 0, terminal
    assert rows[-3]["reward"] == 0.0 and rows[-3]["done"] == 1.0


def test_high_level_hindsight_actions_goals_and_rewards():
    env = get_task("fetch-slippery-push").make()
    goal_reached = env.unwrapped.goal_reached  # the task's own test: xy within 3 cm
    goal = np.array([1.4, 0.8, 0.42], np.float32)
    proposed = [np.full(6, 9.0, np.float32), np.full(6, 8.0, np.float32)]
    steps = [
        {"obs": obs_with([1, 1, 1, 2, 2, 2]), "subgoal": proposed[0], "next_obs": obs_with([1.1, 1, 1, 1.3, 0.8, 0.42]),
         "next_achieved": np.array([1.3, 0.8, 0.42], np.float32), "reached_subgoal": False},
        {"obs": obs_with([1.1, 1, 1, 1.3, 0.8, 0.42]), "subgoal": proposed[1],
         "next_obs": obs_with([1.2, 1, 1, 1.39, 0.8, 0.42]), "next_achieved": np.array([1.39, 0.8, 0.42], np.float32),
         "reached_subgoal": True},
    ]
    rows = high_level_transitions(steps, goal, goal_reached, 3, np.random.default_rng(0))
    assert len(rows) == 2 * 4
    # hindsight action: a missed subgoal is replaced by the subgoal-space state reached; a reached one is kept
    for row in rows[:4]:
        np.testing.assert_array_equal(row["action"], steps[0]["next_obs"][:6])
    for row in rows[4:]:
        np.testing.assert_array_equal(row["action"], proposed[1])
    # the real goal: missed at step 0 (10 cm off), reached at step 1 (1 cm off) -> 0 and terminal
    np.testing.assert_array_equal(rows[0]["goal"], goal)
    assert (rows[0]["reward"], rows[0]["done"]) == (-1.0, 0.0)
    assert (rows[4]["reward"], rows[4]["done"]) == (0.0, 1.0)
    # hindsight goals: the episode's final achieved goal first
    np.testing.assert_array_equal(rows[1]["goal"], steps[1]["next_achieved"])
    assert rows[1]["reward"] == -1.0  # step 0 ended 9 cm from the final achieved goal
    for row in rows[5:]:  # step 1's replay goals can only be its own achieved goal
        np.testing.assert_array_equal(row["goal"], steps[1]["next_achieved"])
        assert (row["reward"], row["done"]) == (0.0, 1.0)
    pen = penalty_transition(steps[0]["obs"], proposed[0], steps[0]["next_obs"], goal, 8)
    assert pen["reward"] == -8.0 and pen["done"] == 1.0 and (pen["action"] == proposed[0]).all()


def test_subgoal_testing_penalises_missed_tested_subgoals_and_acts_greedily(monkeypatch):
    for prob in (1.0, 0.0):
        agent = make_agent(subgoal_test_prob=prob, updates_per_episode=1)
        calls = {"low": 0, "high": 0}
        explore = agent._explore

        def spy(level, *a, **kw):
            calls["low" if level is agent.low else "high"] += 1
            return explore(level, *a, **kw)

        monkeypatch.setattr(agent, "_explore", spy)
        agent.learn(100)  # two episodes, untrained: nearly every subgoal is missed
        buf = agent.buffers[1]
        rew, done = buf.data["reward"][:buf.size, 0], buf.data["done"][:buf.size, 0]
        n_pen = int(np.sum(rew == -agent.H))
        assert np.all(done[rew == -agent.H] == 1.0)
        if prob == 1.0:
            assert calls["low"] == 0 and calls["high"] > 0  # tested subgoals: level 0 acts greedily
            # one penalty per missed subgoal; every high-level step adds 1 + 3 rows, a penalty one more
            assert n_pen > 0 and buf.size == 4 * calls["high"] + n_pen
        else:
            assert n_pen == 0 and calls["low"] == 100


@pytest.mark.parametrize("bound", ["clipped", "sigmoid"])
def test_value_targets_are_bounded_to_minus_H_zero(bound):
    """Q of a -1-per-step reward over at most H steps lies in [-H, 0]: the sigmoid critic's output is bounded;
    the clipped critic's targets are, even when its weights put its raw output far outside the range."""
    agent = make_agent(critic_bound=bound)
    for level, gdim, adim in ((agent.low, 6, 4), (agent.high, 3, 6)):
        with torch.no_grad():
            for p in level.critic.parameters():
                p.mul_(30.0)
        for scale in (1.0, 1e3):
            batch = {"obs": torch.randn(256, 25) * scale, "goal": torch.randn(256, gdim) * scale,
                     "action": torch.randn(256, adim) * scale, "next_obs": torch.randn(256, 25) * scale,
                     "reward": -torch.randint(0, 2, (256, 1)).float(), "done": torch.randint(0, 2, (256, 1)).float()}
            if bound == "clipped":
                target = level.target(batch)
                assert target.shape == (256, 1) and target.min() >= -agent.H and target.max() <= 0.0
            else:
                with torch.no_grad():
                    q = level.q(batch["obs"], batch["goal"], batch["action"])
                assert q.min() >= -agent.H and q.max() <= 0.0


def test_learn_is_resumable_in_chunks():
    a, b = make_agent(), make_agent()
    a.learn(120)
    b.learn(37)
    b.learn(83)
    assert a.env_steps == b.env_steps == 120 and a.episodes == b.episodes == 2
    for pa, pb in zip(a.state_dict()["low"].values(), b.state_dict()["low"].values()):
        torch.testing.assert_close(pa, pb)


def test_checkpoint_roundtrip_restores_buffers_nets_and_rng():
    a = make_agent()
    a.learn(110)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    b = make_agent()
    b.load_state_dict(torch.load(buf, weights_only=True))
    assert (b.env_steps, b.episodes) == (110, 2) and b.buffers[0].size == a.buffers[0].size
    np.testing.assert_array_equal(b.buffers[1].data["action"], a.buffers[1].data["action"])
    assert b.rng.random() == a.rng.random()
    obs = get_task("fetch-slippery-push").make().reset(seed=1)[0]
    a.reset_episode(), b.reset_episode()
    np.testing.assert_allclose(a.act(obs), b.act(obs))
    with pytest.raises(ValueError, match="H="):
        make_agent(H=5).load_state_dict(a.state_dict())


def test_run_trial_checkpoints_and_resumes(tmp_path, capsys):
    t = TrialConfig(task="fetch-slippery-push", method="hac", env_steps=300, eval_every=100, eval_episodes=2,
                    settings=FAST)
    seen = {"n": 0}

    def stop(row):
        seen["n"] += 1
        if seen["n"] == 3:
            raise KeyboardInterrupt

    store = ArtifactStore(tmp_path / "store")
    with pytest.raises(KeyboardInterrupt):
        run_trial(t, tmp_path / "run", store=store, progress=False, on_eval=stop)
    summary = run_trial(t, tmp_path / "run", store=store, progress=False)
    assert "resuming at 100 env steps" in capsys.readouterr().err
    assert summary["status"] == "complete" and summary["env_steps"] == 300
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [0, 100, 200, 300]
    assert float(rows[-1]["episodes"]) == 6 and float(rows[-1]["H"]) == 8


def test_bad_settings_are_user_errors():
    from reskill_bench.errors import UserError

    for bad in ({"H": 1}, {"subgoal_test_prob": 1.5}, {"n_hindsight_goals": 0}, {"critic_bound": "tanh"}):
        method = get_method("hac")
        with pytest.raises(UserError, match="method hac"):
            method.check_config(method.make_config(bad))


def test_reach_task_has_a_gripper_only_subgoal_space_and_the_goal_test():
    task, method = get_task("fetch-reach-stock"), get_method("hac")
    agent = method.build_agent(task, method.make_config(FAST), 0, {}, task.make)
    assert agent.sub_dim == 3 and agent.sub_low.shape == agent.sub_high.shape == (3,)
    env = agent.env.unwrapped
    g = np.array([1.3, 0.7, 0.5])
    assert env.goal_reached(g, g + 0.049 / np.sqrt(3)) and not env.goal_reached(g, g + [0.06, 0, 0])
    agent.learn(120)  # two episodes: subgoals, hindsight rows and updates all in 3-d
    assert agent.env_steps == 120 and agent.buffers[0].data["goal"].shape[1] == 3
    obs, _ = agent.env.reset(seed=1)
    agent.reset_episode()
    assert agent.act(obs).shape == (4,)
