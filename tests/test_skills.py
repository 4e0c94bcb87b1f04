"""Skill models: training, the flow prior, checkpoints, and the meaningful-skill analysis."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from reskill_bench.analysis.stats import Estimate, fraction_ci
from reskill_bench.cli import main
from reskill_bench.data.windows import Windows
from reskill_bench.errors import UserError
from reskill_bench.reskill.meaningful import meaningful
from reskill_bench.reskill.model import SkillModel, load_skill_model, save_skill_model
from reskill_bench.reskill.skill_config import PAPER, RELEASED, get_config
from reskill_bench.reskill.train import train_skill_model
from reskill_bench.reskill.model import gaussian_log_prob
from reskill_bench.tasks import get_task
from reskill_bench.tasks.demonstrators import get_demonstrator

H = 10


def _collect_windows(episodes: int, seed: int = 0) -> Windows:
    """Real demonstrations on fetch-place-multigoal (push and pick-and-place alternating), cut into windows."""
    env = get_task("fetch-place-multigoal").make()
    rng = np.random.default_rng(seed)
    states, actions, eps = [], [], []
    for ep in range(episodes):
        demo = get_demonstrator(("push", "pick-and-place")[ep % 2])
        demo.reset(rng)
        obs, _ = env.reset(seed=seed + ep)
        s_ep, a_ep = [], []
        for _ in range(50):
            a = demo.act(obs)
            s_ep.append(env.unwrapped.skill_state(obs))
            a_ep.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                break
        s_ep, a_ep = np.asarray(s_ep, np.float32), np.asarray(a_ep, np.float32)
        for t in range(len(s_ep) - H + 1):
            states.append(s_ep[t:t + H])
            actions.append(a_ep[t:t + H])
            eps.append(ep)
    env.close()
    return Windows(np.stack(states), np.stack(actions), np.asarray(eps, np.int64))


def _split(w: Windows, n_val_episodes: int) -> tuple[Windows, Windows]:
    cut = w.episodes.max() + 1 - n_val_episodes
    tr, va = w.episodes < cut, w.episodes >= cut
    return (Windows(w.states[tr], w.actions[tr], w.episodes[tr]),
            Windows(w.states[va], w.actions[va], w.episodes[va]))


@pytest.fixture(scope="module")
def windows() -> tuple[Windows, Windows]:
    torch.set_num_threads(1)
    return _split(_collect_windows(16), n_val_episodes=4)


@pytest.fixture(scope="module")
def trained(windows):
    train, val = windows
    config = dataclasses.replace(PAPER, epochs=5, lr=1e-3, flow_lr=1e-3, batch_size=64)
    return train_skill_model(train, val, config, progress=False)


def test_training_loss_falls(trained, windows):
    model, history = trained
    assert len(history) == 5
    first, last = history[0], history[-1]
    assert last["train_recon"] < 0.7 * first["train_recon"], history
    assert last["val_recon"] < first["val_recon"], history
    assert all(np.isfinite(r["train_loss"]) for r in history)
    # The embedding moves while the flow chases it, so the flow's NLL need not fall epoch by epoch; what
    # must hold is that the fitted prior explains the final held-out skills better than N(0, I) does.
    _, val = windows
    with torch.no_grad():
        mu, _ = model.encode(torch.as_tensor(val.states), torch.as_tensor(val.actions))
        nll_prior = -model.prior_log_prob(mu, torch.as_tensor(val.states[:, 0])).mean()
    assert float(nll_prior) < float(-gaussian_log_prob(mu).mean()) - 0.5


def test_released_config_trains_and_decodes_one_state(windows, tmp_path):
    train, val = windows
    config = dataclasses.replace(RELEASED, epochs=1)
    model, history = train_skill_model(train, val, config, progress=False)
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in model.decoder.modules())
    path = save_skill_model(model, tmp_path / "released.pt")
    loaded = load_skill_model(path)
    s = torch.as_tensor(val.states[:1, 0])
    a = loaded.decode(torch.zeros(1, loaded.z_dim), s)  # batch of one: BatchNorm must be in eval mode
    assert a.shape == (1, 4) and bool((a.abs() <= 1).all())


def _scrambled_flow_model(state_dim: int = 6) -> SkillModel:
    """A model whose flow has large random weights, so the couplings are far from the identity."""
    torch.manual_seed(1)
    model = SkillModel(PAPER, state_dim, 4)
    with torch.no_grad():
        for p in model.prior.parameters():
            p.normal_(0.0, 0.15)
    return model


def test_flow_is_invertible_and_log_density_is_a_change_of_variables():
    model = _scrambled_flow_model()
    z = torch.randn(64, 4)
    s0 = torch.randn(64, 6)
    g = model.z_to_prior(z, s0)
    assert (g - z).abs().max() > 0.1  # not trivially the identity
    assert torch.allclose(model.prior_to_z(g, s0), z, atol=1e-5, rtol=0)
    g2 = torch.randn(64, 4)
    assert torch.allclose(model.z_to_prior(model.prior_to_z(g2, s0), s0), g2, atol=1e-5, rtol=0)
    # log p(z | s) = log N(f(z); 0, I) + log |det df/dz|, the Jacobian by autograd, one state at a time.
    logp = model.prior_log_prob(z, s0)
    for i in range(8):
        jac = torch.autograd.functional.jacobian(lambda x: model.z_to_prior(x[None], s0[i:i + 1])[0], z[i])
        expected = gaussian_log_prob(g[i]) + torch.linalg.slogdet(jac)[1]
        assert abs(float(logp[i].detach()) - float(expected.detach())) < 1e-4


def test_prior_sampling_is_deterministic_given_base_noise():
    model = _scrambled_flow_model()
    s0 = torch.randn(5, 6)
    za = model.sample_prior(s0, generator=torch.Generator().manual_seed(3))
    zb = model.sample_prior(s0, generator=torch.Generator().manual_seed(3))
    assert torch.equal(za, zb)
    g = torch.randn(5, 4, generator=torch.Generator().manual_seed(3))
    assert torch.allclose(model.prior_to_z(g, s0), za)


def test_prior_learns_a_state_conditional_distribution():
    """Skills whose distribution depends on the start state: the trained flow must tell the states apart."""
    torch.manual_seed(0)
    model = SkillModel(dataclasses.replace(PAPER, normalize_states=False), 3, 4)
    opt = torch.optim.Adam(model.prior.parameters(), lr=3e-3)
    for _ in range(400):
        side = torch.randint(0, 2, (256, 1)).float() * 2 - 1  # state +-1 in the first coordinate
        s0 = torch.cat([side, torch.zeros(256, 2)], dim=1)
        z = torch.randn(256, 4) * 0.3 + 2.0 * side
        loss = -model.prior_log_prob(z, s0).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        plus = model.sample_prior(torch.tensor([[1.0, 0, 0]]).repeat(2000, 1), generator=gen)
        minus = model.sample_prior(torch.tensor([[-1.0, 0, 0]]).repeat(2000, 1), generator=gen)
    assert torch.allclose(plus.mean(0), torch.full((4,), 2.0), atol=0.3)
    assert torch.allclose(minus.mean(0), torch.full((4,), -2.0), atol=0.3)
    assert float(plus.std(0).max()) < 0.6


def test_checkpoint_round_trip(trained, windows, tmp_path):
    model, history = trained
    path = save_skill_model(model, tmp_path / "m.pt", meta={"final": history[-1], "dataset_hash": "abc"})
    raw = torch.load(path, weights_only=True)
    assert raw["config"]["name"] == "paper" and raw["state_dim"] == 28
    loaded = load_skill_model(path)
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    assert (loaded.z_dim, loaded.horizon, loaded.state_dim, loaded.action_dim) == (4, H, 28, 4)
    assert loaded.config == model.config and loaded.meta["dataset_hash"] == "abc"
    _, val = windows
    s = torch.as_tensor(val.states[:7, 0])
    g = torch.randn(7, 4)
    with torch.no_grad():
        assert torch.equal(loaded.prior_to_z(g, s), model.prior_to_z(g, s))
        assert torch.equal(loaded.decode(g, s), model.decode(g, s))
        mu, log_std = loaded.encode(torch.as_tensor(val.states[:7]), torch.as_tensor(val.actions[:7]))
    assert mu.shape == log_std.shape == (7, 4)
    assert torch.equal(loaded.state_std, model.state_std)


def test_meaningful_counts_a_hand_made_case():
    start = np.array([1.3, 0.7, 0.425])
    steps = np.linspace(0.0, 1.0, H + 1)[:, None]
    moved_2cm = start + steps * np.array([0.02, 0.0, 0.0])
    moved_half_cm = start + steps * np.array([0.0, 0.005, 0.0])
    there_and_back = start + np.sin(np.pi * steps) * np.array([0.0, 0.0, 0.03])  # lifted 3 cm, put back
    assert meaningful(moved_2cm) is True
    assert meaningful(moved_half_cm) is False
    assert meaningful(there_and_back) is True
    assert meaningful(moved_half_cm, threshold=0.004) is True
    batch = meaningful(np.stack([moved_2cm, moved_half_cm, there_and_back]))
    assert batch.tolist() == [True, False, True]


def test_fraction_ci_is_seeded_and_covers_the_fraction():
    x = np.array([1] * 30 + [0] * 70)
    a, b = fraction_ci(x, seed=4), fraction_ci(x, seed=4)
    assert a == b and a.value == pytest.approx(0.3) and a.lo < 0.3 < a.hi
    assert fraction_ci(np.ones(10)) == Estimate(1.0, 1.0, 1.0)
    groups = np.repeat(np.arange(20), 5)
    ci = fraction_ci(x, groups, seed=0)
    assert ci.value == pytest.approx(0.3) and ci.lo <= 0.3 <= ci.hi


def test_config_overrides():
    c = get_config("paper", {"beta": "1e-3", "decoder_hidden": "32,16", "decoder_batchnorm": "true"})
    assert c.beta == 1e-3 and c.decoder_hidden == (32, 16) and c.decoder_batchnorm is True
    assert get_config("released").flow_lr == 1e-3 and get_config("released").kl_reduction == "sum"
    with pytest.raises(UserError, match="betta"):
        get_config("paper", {"betta": "1"})
    with pytest.raises(UserError, match="epochs"):
        get_config("paper", {"epochs": "many"})
    with pytest.raises(UserError, match="paper"):
        get_config("papr")


def test_skills_eval_cli(trained, tmp_path, capsys):
    model, _ = trained
    path = save_skill_model(model, tmp_path / "m.pt")
    assert main(["skills-eval", str(path), "--task", "fetch-slippery-push", "--samples", "3", "--skills-per-episode", "1",
                 "--fidelity-episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for source in ("prior", "isotropic"):
        s = out[source]
        assert s["executions"] == 3 and 0.0 <= s["ci_low"] <= s["meaningful"] <= s["ci_high"] <= 1.0
        assert 0.0 <= s["actions_at_bounds"] <= 1.0
    assert out["heldout"] is None
    f = out["fidelity"]
    assert f["demonstrators"] == ["push"] and f["episodes"] == 2
    assert 0.0 <= f["oracle_success"] <= f["oracle_success_any_step"] <= 1.0
    assert len(f["action_mse_by_step"]) == 50 and f["action_mse"] > 0


def test_corrupt_or_foreign_checkpoint_exits_2(tmp_path, capsys):
    torn = tmp_path / "torn.pt"
    torn.write_bytes(b"PK\x03\x04 not really a zip")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    for path in (torn, foreign, tmp_path / "missing.pt"):
        code = main(["skills-eval", str(path), "--task", "fetch-slippery-push", "--samples", "1"])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
        with pytest.raises(UserError):
            load_skill_model(path)


def test_train_skills_cli_trains_once_then_reuses(tmp_path, capsys, monkeypatch):
    from reskill_bench.data import collect_dataset
    from reskill_bench.store import ArtifactStore

    monkeypatch.setenv("RESKILL_BENCH_CACHE", str(tmp_path / "cache"))
    data = collect_dataset("fetch-place-multigoal", 6, seed=0, store=ArtifactStore(tmp_path / "cache"),
                           progress=False)
    argv = ["train-skills", str(data), "--set", "epochs=2", "--set", "batch_size=32", "--threads", "1",
            "--no-progress", "--out", str(tmp_path / "copy.pt")]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "trained" in first and "reused" not in first
    [key] = ArtifactStore(tmp_path / "cache").list("skill-model")
    art = tmp_path / "cache" / "skill-model" / key
    lines = (art / "metrics.csv").read_text().splitlines()
    assert lines[0].startswith("epoch,") and len(lines) == 3
    assert any((art / "tb").iterdir())
    model = load_skill_model(tmp_path / "copy.pt")
    assert model.meta["dataset_path"].endswith("data.hdf5") and model.meta["final"]["epoch"] == 2
    mtime = (art / "model.pt").stat().st_mtime_ns
    # The artifact directory names the same dataset: same content hash, so nothing is trained again.
    assert main(argv[:1] + [str(data.parent)] + argv[2:]) == 0
    assert "reused" in capsys.readouterr().out
    assert (art / "model.pt").stat().st_mtime_ns == mtime
    # A held-out reconstruction figure comes from the dataset the checkpoint records.
    assert main(["skills-eval", str(art), "--task", "fetch-table-cleanup", "--samples", "2", "--fidelity-episodes", "0",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["skills_per_episode"] == 5 and 2 <= out["prior"]["executions"] <= 10  # a whole episode each
    heldout = out["heldout"]
    assert heldout["windows"] > 0 and heldout["recon_mse"] > 0
    assert main(["train-skills", str(data), "--set", "bogus=1"]) == 2
    assert "bogus" in capsys.readouterr().err
