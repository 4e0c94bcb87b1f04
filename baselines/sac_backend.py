"""Which library runs a SAC learner: ``sb3`` (Stable-Baselines3, torch) or ``sbx`` (SBX, its JAX port).

Every SAC-based method (``sac``, ``sac-her``, ``parrot``, ``bc-finetune`` with ``rl=sac``) takes the setting
``backend``. Both backends share SB3's off-policy loop and replay buffers (SBX subclasses SB3's
``OffPolicyAlgorithm``), so warm-up, ``train_freq``/``gradient_steps``, timeout handling and HER's relabelling
(SB3's own ``HerReplayBuffer``, same strategy and ``n_sampled_goal``) are the same code; what differs is the
update (a jitted XLA step in SBX), the networks' initialisation and the RNG streams. SBX's actor is the same
squashed Gaussian (log-std clipped to [-20, 2]), its twin critics and entropy tuning follow the same
SAC-v2 recipe with the same hyperparameters.

``sb3`` stays the default: every committed trial ran on it, and the field is left out of a trial's identity
while it has its default value (``hash: omit-default``), so those trials keep their hashes. ``sbx`` is an
optional extra (``pip install -e ".[sbx]"``); docs/performance.md has what it saves on this project's
machines (``benchmarks/sac_her_cost.py`` measures both side by side) and how its trials compare.

Checkpoints stay tensors only: SBX's train states (parameters, target parameters, Adam moments, step
counts) and its PRNG keys are flattened by their pytree paths into a dict of tensors, and read back into
the freshly built model's trees, which must have the same paths.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np
import torch

from reskill_bench.errors import UserError

BACKENDS = ("sb3", "sbx")
INSTALL_HINT = 'pip install -e ".[sbx]"'


def check_backend(method: str, backend: str) -> None:
    """One line if ``backend`` is not one of :data:`BACKENDS` (a config check: resolving a trial's hash must
    not need the backend's library, so committed SBX trials resolve where SBX is not installed)."""
    if backend not in BACKENDS:
        from reskill_bench.errors import unknown_name

        raise unknown_name(f"backend of method {method}", backend, BACKENDS)


def require_backend(backend: str) -> None:
    """One line naming the install if ``backend``'s library is missing (when a model is built)."""
    if backend == "sbx" and importlib.util.find_spec("sbx") is None:
        raise UserError(f"backend=sbx needs SBX, which is not installed: {INSTALL_HINT}")


def is_sbx(model) -> bool:
    return any(c.__module__.split(".")[0] == "sbx" for c in type(model).__mro__)


def sac_class(backend: str, warmup_from_policy: bool = False) -> type:
    """The SAC class of ``backend``; with ``warmup_from_policy`` its warm-up acts with the current policy
    instead of uniform random actions (bc-finetune's warm-up from the cloned policy)."""
    if backend == "sbx":
        import sbx

        base = sbx.SAC
    else:
        from stable_baselines3 import SAC

        base = SAC
    if not warmup_from_policy:
        return base
    if backend not in _WARMUP_CLASSES:
        _WARMUP_CLASSES[backend] = _policy_warmup(base)
    return _WARMUP_CLASSES[backend]


_WARMUP_CLASSES: dict[str, type] = {}


def _policy_warmup(base: type) -> type:
    class PolicyWarmupSAC(base):
        """SAC whose warm-up actions come from the current policy, not from uniform random actions."""

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            # SB3's loop draws uniform actions while num_timesteps < learning_starts: pass 0 instead.
            return super()._sample_action(0, action_noise, n_envs)

    PolicyWarmupSAC.__qualname__ = f"PolicyWarmup{base.__name__}"
    return PolicyWarmupSAC


def build_sac(backend: str, policy: str, env, seed: int, net_arch: list[int], sac_kwargs: dict[str, Any],
              warmup_from_policy: bool = False, **extra: Any):
    """A SAC model of ``backend`` on ``env`` with the method's hyperparameters (``sac_kwargs``: the config's
    SAC fields, without ``net_arch`` and ``backend``)."""
    require_backend(backend)
    cls = sac_class(backend, warmup_from_policy)
    if backend == "sbx":
        return cls(policy, env, seed=seed, verbose=0, policy_kwargs={"net_arch": list(net_arch)},
                   **sac_kwargs, **extra)
    return cls(policy, env, seed=seed, device="cpu", verbose=0, policy_kwargs={"net_arch": list(net_arch)},
               **sac_kwargs, **extra)


# -- SBX state as tensors ------------------------------------------------------------------------------
def _trees(model) -> dict[str, Any]:
    return {"actor": model.policy.actor_state, "qf": model.policy.qf_state, "ent_coef": model.ent_coef_state,
            "keys": {"model": model.key, "policy": model.policy.key, "noise": model.policy.noise_key}}


def sbx_state(model) -> dict[str, dict[str, torch.Tensor]]:
    """Every array leaf of the SBX model's train states and PRNG keys, by pytree path, as a tensor."""
    import jax

    out: dict[str, dict[str, torch.Tensor]] = {}
    for name, tree in _trees(model).items():
        leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
        out[name] = {jax.tree_util.keystr(path): torch.from_numpy(np.array(leaf)) for path, leaf in leaves}
    return out


def load_sbx_state(model, state: dict[str, dict[str, torch.Tensor]]) -> None:
    """Write a :func:`sbx_state` dict back into the model's trees (same paths, shapes and dtypes)."""
    import jax
    import jax.numpy as jnp

    trees = _trees(model)
    if set(state) != set(trees):
        raise ValueError(f"checkpoint's SBX state has parts {sorted(state)}, the model {sorted(trees)}")
    rebuilt = {}
    for name, tree in trees.items():
        leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
        saved = state[name]
        paths = [jax.tree_util.keystr(p) for p, _ in leaves]
        if set(paths) != set(saved):
            raise ValueError(f"checkpoint's SBX {name} state does not match the model (another net_arch?)")
        new = []
        for path, (_, leaf) in zip(paths, leaves):
            arr = saved[path].numpy()
            if np.shape(leaf) != arr.shape:
                raise ValueError(f"checkpoint's SBX {name}{path} has shape {arr.shape}, the model {np.shape(leaf)}")
            new.append(type(leaf)(arr.item()) if isinstance(leaf, int | float) else jnp.asarray(arr, leaf.dtype))
        rebuilt[name] = jax.tree_util.tree_unflatten(treedef, new)
    model.policy.actor_state, model.policy.qf_state = rebuilt["actor"], rebuilt["qf"]
    model.ent_coef_state = rebuilt["ent_coef"]
    keys = rebuilt["keys"]
    model.key, model.policy.key, model.policy.noise_key = keys["model"], keys["policy"], keys["noise"]
    model.actor, model.qf = model.policy.actor, model.policy.qf


def load_actor_mlp(model, trunk: list[tuple[torch.Tensor, torch.Tensor]], head: tuple[torch.Tensor, torch.Tensor],
                   log_std_bias: float) -> None:
    """Set the SBX actor's mean path to an MLP's (torch Linear weights: out x in) and its log-std head to
    zero weights with bias ``log_std_bias`` (bc-finetune's initial exploration std)."""
    import jax.numpy as jnp
    from flax.core import freeze, unfreeze

    params = unfreeze(model.policy.actor_state.params)
    layers = params["params"]
    if len(layers) != len(trunk) + 2:
        raise ValueError(f"SBX actor has {len(layers)} dense layers, the MLP {len(trunk)} + mean + log-std")
    for i, (w, b) in enumerate([*trunk, head]):
        dense = layers[f"Dense_{i}"]
        if tuple(dense["kernel"].shape) != tuple(w.T.shape):
            raise ValueError(f"SBX actor layer {i} is {tuple(dense['kernel'].shape)}, the MLP's {tuple(w.T.shape)}")
        dense["kernel"], dense["bias"] = jnp.asarray(w.T.numpy()), jnp.asarray(b.numpy())
    log_std = layers[f"Dense_{len(trunk) + 1}"]
    log_std["kernel"] = jnp.zeros_like(log_std["kernel"])
    log_std["bias"] = jnp.full_like(log_std["bias"], log_std_bias)
    was_frozen = not isinstance(model.policy.actor_state.params, dict)
    model.policy.actor_state = model.policy.actor_state.replace(params=freeze(params) if was_frozen else params)
