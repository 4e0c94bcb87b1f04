"""The NumPy inference copies the ReSkill agent uses per step agree with the skill model they copy."""

import numpy as np
import pytest
import torch
import zuko

from reskill_bench.reskill.inference import numpy_prior_inverse, numpy_state_normalizer
from reskill_bench.reskill.model import SkillModel
from reskill_bench.reskill.skill_config import get_config

DS, DA = 12, 4


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = SkillModel(get_config("paper"), state_dim=DS, action_dim=DA)
    with torch.no_grad():  # a fitted normaliser and a flow moved off its initialisation, as after training
        m.state_mean.copy_(torch.randn(DS))
        m.state_std.copy_(torch.rand(DS) + 0.3)
        for p in m.prior.parameters():
            p.mul_(1.5).add_(0.05 * torch.randn_like(p))
    return m.eval()


def test_prior_inverse_matches_the_flow(model):
    inv = numpy_prior_inverse(model, numpy_state_normalizer(model))
    assert inv is not None
    rng = np.random.default_rng(3)
    g = rng.normal(size=(64, model.z_dim)).astype(np.float32)
    s = (rng.normal(size=(64, DS)) * 2).astype(np.float32)
    with torch.no_grad():
        ref = model.prior_to_z(torch.from_numpy(g), torch.from_numpy(s)).numpy()
        back = model.z_to_prior(torch.from_numpy(inv(g, s)), torch.from_numpy(s)).numpy()
    np.testing.assert_allclose(inv(g, s), ref, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(back, g, atol=1e-4)  # it is the flow's inverse: forward maps it back to g
    np.testing.assert_allclose(inv(g[0], s[0]), ref[0], atol=1e-5, rtol=1e-5)  # batch 1, as the agent calls it
    assert inv(g[0], s[0]).dtype == np.float32


def test_prior_inverse_refuses_another_flow(model):
    class OtherPrior(SkillModel):
        pass

    other = OtherPrior(get_config("paper"), state_dim=DS, action_dim=DA)
    other.prior = zuko.flows.MAF(other.z_dim, context=DS, transforms=2)  # autoregressive: not copied
    assert numpy_prior_inverse(other, numpy_state_normalizer(other)) is None
    assert numpy_prior_inverse(model, None) is None
