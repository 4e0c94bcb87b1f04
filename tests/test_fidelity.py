"""The fidelity oracle: the simulator copy is exact, so a model that replays the look-ahead reproduces the
demonstrator; a model that ignores its skill does not."""

from __future__ import annotations

import pytest
import torch

import reskill_bench  # noqa: F401
from reskill_bench.errors import UserError
from reskill_bench.reskill.fidelity import demonstrator_episode, measure_fidelity, oracle_episode
from reskill_bench.tasks import get_task
from reskill_bench.tasks.demonstrators import get_demonstrator


class ReplayModel:
    """A stand-in skill model whose skill *is* the window's actions: decode replays them in order."""

    horizon, state_dim, action_dim = 10, 28, 4

    def __init__(self, corrupt: float = 0.0):
        self.corrupt, self._z, self._t = corrupt, None, 0

    def encode(self, states, actions):
        self._t = 0
        return actions.reshape(1, -1).clone(), None

    def decode(self, z, s):
        a = z.reshape(self.horizon, self.action_dim)[self._t % self.horizon].clone()
        self._t += 1
        if self.corrupt:
            a[:3] = torch.clamp(a[:3] + self.corrupt, -1, 1)  # a constant drift: the skill is not the oracle's
        return a[None]


@pytest.mark.parametrize("task,demo", [("fetch-place-multigoal", "pick-and-place"), ("fetch-slippery-push", "push")])
def test_a_perfect_replay_reproduces_the_demonstrator_exactly(task, demo):
    env = get_task(task).make()
    for seed in range(3):
        ep = oracle_episode(ReplayModel(), env, get_demonstrator(demo, noise=0.0), seed)
        last, any_step = demonstrator_episode(env, get_demonstrator(demo, noise=0.0), seed)
        assert (ep.success, ep.success_any_step) == (last, any_step)
        assert ep.sq_errors.shape == (50, 4)
        assert ep.sq_errors.max() < 1e-10  # the rewound simulator gave the live demonstrator the same states


def test_a_drifting_skill_loses_success_and_shows_action_error(monkeypatch):
    good = measure_fidelity(ReplayModel(), "fetch-place-multigoal", episodes=4, demonstrators=["push"])
    bad = measure_fidelity(ReplayModel(corrupt=0.6), "fetch-place-multigoal", episodes=4, demonstrators=["push"])
    assert good["ratio"] == pytest.approx(1.0) and good["action_mse"] < 1e-10
    assert bad["oracle_success"] < good["oracle_success"] and bad["action_mse"] > 0.01
    assert good["per_demonstrator"]["push"]["episodes"] == 4 and len(good["ci"]) == 2


def test_fidelity_refuses_a_mismatched_task():
    with pytest.raises(UserError, match="skill state"):
        measure_fidelity(ReplayModel(), "fetch-hook", episodes=1)
