"""The method plugin API and registry.

A *method* is what a row of a results table names: ReSkill, an ablation, a baseline. It is a subclass of
:class:`Method` that declares

- ``name`` and a one-line ``description``;
- ``config_class``: a dataclass of its hyperparameters (``--set key=value`` overrides are validated against
  it, unknown keys are errors), and optionally ``presets`` (named configurations such as ``paper``/``released``);
- :meth:`Method.artifacts`: the offline prerequisites it needs (datasets, skill models, priors), built once
  through the artifact store and shared by every trial that needs the same ones;
- :meth:`Method.build_agent`: an :class:`~reskill_bench.agents.base.Agent` for (task, config, seed).

Methods are discovered through the ``reskill_bench.methods`` entry-point group (the built-ins register the
same way a third-party package does) or named directly as ``package.module:Class``.
"""

from __future__ import annotations

import dataclasses
import importlib
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from reskill_bench.errors import UserError, unknown_name
from reskill_bench.settings import apply_settings

if TYPE_CHECKING:
    import gymnasium as gym

    from reskill_bench.agents.base import Agent
    from reskill_bench.tasks import TaskSpec

ENTRY_POINT_GROUP = "reskill_bench.methods"


@dataclass(frozen=True)
class ArtifactSpec:
    """An offline prerequisite: its kind, everything that determines it, and how to build it.

    Its store key is the hash of ``kind``, ``version`` and ``params``, with the identities of its ``deps``
    beside the params when it has any (:meth:`key_params`): known before anything is built, so equal specs
    from different trials are built once, and an artifact in the store is found without its dependencies
    (a shipped skill model needs no dataset). ``build(out_dir, deps)`` writes the artifact's files into
    ``out_dir`` (a fresh directory the store renames into place only when ``build`` returns), given the
    paths of ``deps`` by name; :meth:`build_in` is the one place that calls it.
    """

    kind: str
    params: Mapping[str, Any]
    build: Callable[..., Any] = field(compare=False, repr=False)
    deps: Mapping[str, ArtifactSpec] = field(default_factory=dict)
    #: the recipe's version: bump it when the same params would now build something else
    version: int | str = 1
    #: the file of the artifact's directory its users are handed (a dataset's ``data.hdf5``); "" the directory
    file: str = ""
    #: ``build`` also takes ``scratch=``: a directory that outlives an interrupted build (finished chunks, a
    #: training state) so that building again continues; removed once the artifact is complete
    resumable: bool = field(default=False, compare=False)
    #: a method's entry that it names only so that the trial records its key (the dataset a prior was trained
    #: from: ``sweep`` re-runs a trial when that key changes) and whose path its agent never reads: it is
    #: built only when an artifact that depends on it must be built, so a store holding the shipped prior
    #: needs no dataset; the agent gets the path it has or would have in the store
    record_only: bool = field(default=False, compare=False)

    def key_params(self) -> dict[str, Any]:
        """What the store hashes: the params alone for an artifact without dependencies (a dataset, keyed as
        ``collect`` keys it), else the params beside the identity of every dependency."""
        return dict(self.params) if not self.deps else self._nested()

    def _nested(self) -> dict[str, Any]:
        # How a spec with dependencies is hashed, and how a dependency is named inside its users' keys.
        return {"params": dict(self.params),
                "deps": {name: {"kind": d.kind, **d._nested()} for name, d in sorted(self.deps.items())}}

    def store_key(self) -> str:
        """The store key this spec builds to: equal for the same build, so a sweep builds each once."""
        from reskill_bench.store import ArtifactStore

        return ArtifactStore.key(self.kind, self.key_params(), self.version)

    def path(self, store) -> Path:
        """Where the artifact is, or would be, in ``store``: its directory, or its :attr:`file` in it."""
        d = store.path(self.kind, self.store_key())
        return d / self.file if self.file else d

    def exists(self, store) -> bool:
        return store.exists(self.kind, self.store_key())

    def build_in(self, store, deps: Mapping[str, Path]) -> Path:
        """The artifact's :meth:`path`, built into ``store`` first if it is not complete there, given the
        built paths of its dependencies."""
        if not self.exists(store):
            scratch = store.partial_dir(self.kind, self.store_key()) if self.resumable else None
            extra = {} if scratch is None else {"scratch": scratch}
            if scratch is not None:
                scratch.mkdir(parents=True, exist_ok=True)
            store.build(self.kind, self.key_params(), lambda out: self.build(Path(out), deps, **extra), self.version)
            if scratch is not None:
                shutil.rmtree(scratch, ignore_errors=True)
        return self.path(store)

    def recorded(self) -> ArtifactSpec:
        """This spec as a :attr:`record_only` entry of a method's artifacts."""
        return dataclasses.replace(self, record_only=True)


@dataclass(frozen=True)
class ArtifactSettings:
    """Sizes of the offline artifacts a trial builds. ``small`` lets a fresh clone run the chain in minutes."""

    dataset_episodes: int = 10_000
    dataset_workers: int = 2
    skill_epochs: int | None = None  # None: the skill config's own number of epochs
    seed: int = 0
    #: the demonstrations' episode-end rule and noise period (``reskill_bench.data.collect``): the default
    #: runs every episode to the horizon; ``episode_end="success", noise_period=1000`` is the released recipe
    episode_end: str = "horizon"
    noise_period: float = 25.0
    #: ReSkill skill-model fields this profile trains with instead of the ``paper`` preset's, unless a trial
    #: sets them itself (``skills.<field>=...``); the ``released`` preset is never changed
    skill_overrides: tuple[tuple[str, Any], ...] = ()


#: How the CPU profiles train ReSkill's skill model instead of the paper's Adam lr 1e-4 and 128 -> 64 decoder:
#: the paper trains 200 epochs on 40,000 episodes, which a 2-core machine cannot afford. Measured on
#: fetch-place-multigoal (closed-loop oracle success / demonstrator success, 100 episodes per demonstrator):
#: 2,000 episodes x 20 epochs give 0.85 with lr 1e-3 and the paper's decoder, 0.92 with a 256 x 256 decoder;
#: 10,000 episodes x 8 epochs with both give 0.98 (results/ladder/fidelity.json).
CPU_SKILL_RECIPE: tuple[tuple[str, Any], ...] = (("lr", 1e-3), ("decoder_hidden", (256, 256)))

ARTIFACT_PROFILES: dict[str, ArtifactSettings] = {
    "small": ArtifactSettings(dataset_episodes=200, skill_epochs=3, skill_overrides=CPU_SKILL_RECIPE),
    "default": ArtifactSettings(skill_epochs=8, skill_overrides=CPU_SKILL_RECIPE),
    "paper": ArtifactSettings(dataset_episodes=40_000),
}


def artifact_settings(profile: str | ArtifactSettings, **changes: Any) -> ArtifactSettings:
    """The settings of an artifact profile (by name, or given as settings), with ``changes`` applied (None
    values ignored); an unknown profile is a UserError naming the known ones."""
    if isinstance(profile, ArtifactSettings):
        base = profile
    elif profile in ARTIFACT_PROFILES:
        base = ARTIFACT_PROFILES[profile]
    else:
        raise unknown_name("artifact profile", str(profile), ARTIFACT_PROFILES)
    changes = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(base, **changes) if changes else base


class Method:
    """Base class of every method (see the module docstring)."""

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    config_class: ClassVar[type] = type(None)
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    #: the kinds of artifact it needs, for listings (``artifacts()`` says exactly which ones)
    requires: ClassVar[tuple[str, ...]] = ()
    #: evaluation-only methods (``scripted``) are never trained: ``learn`` is not called
    evaluation_only: ClassVar[bool] = False
    #: whether a run resumed from a checkpoint continues exactly as the uninterrupted run would (the contract
    #: test holds every method that claims it to that); SB3-based methods restart the training episode
    exact_resume: ClassVar[bool] = False

    def make_config(self, overrides: Mapping[str, Any] | None = None, task: str | None = None) -> Any:
        """The validated config: the ``preset`` named in ``overrides`` (if any), then the other overrides.

        ``task`` is the task the config is for (a method may use per-task values, e.g. ReSkill's gate).
        """
        overrides = dict(overrides or {})
        preset = overrides.pop("preset", None)
        base: Mapping[str, Any] = {}
        if preset is not None:
            if preset not in self.presets:
                raise unknown_name(f"preset of method {self.name}", str(preset), self.presets)
            base = self.presets[preset]
        return apply_settings(self.name, self.config_class, overrides, base=base)

    def check_config(self, config: Any, task: TaskSpec | None = None) -> None:
        """Refuse a resolved config no run can use on ``task``, before any work starts (a sweep calls it for
        every trial before Ray starts). Default: the generic rules of :func:`check_config_values`; a method
        with constraints of its own (a learner's limits, what it needs of the task) extends this."""
        check_config_values(f"method {self.name}", config)

    def artifacts(self, task: TaskSpec, config: Any, settings: ArtifactSettings) -> dict[str, ArtifactSpec]:
        """Offline prerequisites by name (default: none)."""
        return {}

    def build_agent(self, task: TaskSpec, config: Any, seed: int, artifacts: Mapping[str, Path],
                    env_fn: Callable[[], gym.Env]) -> Agent:
        raise NotImplementedError


#: Generic sanity rules for every method's resolved config (:func:`check_config_values`), by field name
#: (the last part of a dotted path, lower-cased, matched whole or as a ``_``-suffix: ``flow_hidden`` is a
#: ``hidden``). Sizes, rates, counts of updates and clips must be > 0; discounts, probabilities and fractions
#: lie in [0, 1]; coefficients, warm-ups, noise scales and thresholds are >= 0. Every number is finite. A name
#: none of these match (a plugin's ``gripper``) gets no sign rule: its meaning is its method's business.
POSITIVE_NAMES = ("lr", "learning_rate", "batch_size", "n_steps", "epochs", "buffer_size", "hidden", "hidden_sizes",
                  "net_arch", "arch", "mlp", "layers", "dim", "horizon", "interval", "clip_range", "clip_ratio", "tau",
                  "train_freq", "rollout_steps", "max_grad_norm", "updates_per_episode", "updates_per_transition",
                  "state_clip", "z_clip")
NONNEGATIVE_NAMES = ("coef", "steps", "learning_starts", "transitions", "noise", "beta", "gate_c", "gate_k", "h",
                     "n_sampled_goal", "threshold", "margin", "dither", "edge", "divergence", "alpha_init", "kl")
UNIT_NAMES = ("gamma", "gae_lambda", "tau", "prob", "fraction")
WIDTH_NAMES = ("hidden", "hidden_sizes", "net_arch", "arch", "mlp", "layers", "dim")
#: widths (layer sizes, latent dims, layer counts) above this are typos, not experiments
MAX_WIDTH = 2**16
MAX_COUNT = 10**10
#: fields that may take the value -1 (SB3: as many gradient steps as env steps)
MINUS_ONE_OK = ("gradient_steps",)


def _named(name: str, names: tuple[str, ...]) -> bool:
    name = name.lower()
    return any(name == n or name.endswith("_" + n) for n in names)


def _number_problem(name: str, value: Any) -> str | None:
    """Why ``value`` is not a sane value of setting ``name`` (None if it is, or if no rule knows the name)."""
    import math

    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return f"must be a finite number, got {value}"
    if name.lower().startswith("log_") or (_named(name, MINUS_ONE_OK) and value == -1):
        return None
    if _named(name, ("seed",)):
        ok = isinstance(value, int) and 0 <= value < 2**32
        return None if ok else f"must be an integer in [0, {2**32 - 1}], got {value}"
    if _named(name, UNIT_NAMES):
        if _named(name, ("tau",)):
            return None if 0 < value <= 1 else f"must be in (0, 1], got {value}"
        if _named(name, ("fraction",)):
            return None if 0 <= value < 1 else f"must be in [0, 1), got {value}"
        return None if 0 <= value <= 1 else f"must be in [0, 1], got {value}"
    if _named(name, POSITIVE_NAMES):
        if value <= 0:
            return f"must be > 0, got {value}"
    elif _named(name, NONNEGATIVE_NAMES):
        if value < 0:
            return f"must be >= 0, got {value}"
    else:
        return None
    limit = MAX_WIDTH if _named(name, WIDTH_NAMES) else MAX_COUNT
    if isinstance(value, int) and value > limit:
        return f"must be at most {limit}, got {value}"
    return None


def check_config_values(owner: str, config: Any, prefix: str = "") -> None:
    """Refuse a resolved config (a dataclass, possibly nested) with a value no run can use: NaN or infinite
    numbers, negative sizes, zero batch sizes or learning rates, discounts outside [0, 1] (rules above).
    Called for every trial before any work starts, so a sweep refuses a bad row before Ray starts.
    ``owner`` starts the message (``method ppo``)."""
    if not dataclasses.is_dataclass(config):
        return
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            check_config_values(owner, value, f"{path}.")
            continue
        items = value if isinstance(value, (list, tuple)) else [value]
        for item in items:
            problem = _number_problem(f.name, item)
            if problem:
                raise UserError(f"{owner}: setting {path} {problem}")


@dataclass(frozen=True)
class MethodEntry:
    name: str
    target: str  # "module:Class"
    source: str  # the distribution that declared it, or "path"

    def load(self) -> type[Method]:
        return _import_method(self.target)


def _import_method(target: str) -> type[Method]:
    module_name, _, attr = target.partition(":")
    try:
        cls = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise UserError(f"cannot load method {target!r}: {exc}") from None
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise UserError(f"{target!r} is not a reskill_bench.methods.Method subclass")
    return cls


def registered_methods() -> dict[str, MethodEntry]:
    """Every method declared in the ``reskill_bench.methods`` entry-point group, by name."""
    entries: dict[str, MethodEntry] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        source = ep.dist.name if ep.dist is not None else "?"
        entries.setdefault(ep.name, MethodEntry(ep.name, ep.value, source))
    return entries


def get_method(name: str) -> Method:
    """A method instance by registered name, or by ``package.module:Class`` path."""
    if ":" in name:
        return _import_method(name)()
    entries = registered_methods()
    if name not in entries:
        raise unknown_name("method", name, entries)
    return entries[name].load()()
