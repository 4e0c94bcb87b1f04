"""The sweep spec: a schema (unknown keys are errors) and its expansion into trials.

A spec is a ``Benchmark`` in BenchMARL's sense, tasks x methods x seeds, plus the budget every trial gets::

    name: ablations
    tasks: [fetch-slippery-push, fetch-table-cleanup]
    methods:
      reskill: {}                                        # a registered method by name
      reskill-no-residual: {method: reskill, set: {residual: false}}   # a base method with overrides
    seeds: 5                                             # or a list: [0, 3, 7]
    budget: {env_steps: 1_000_000, eval_every: 20_000, eval_episodes: 20}
    resources: {cpus_per_trial: 1, max_retries: 1}
    artifacts: small                                     # a profile, or {profile: default, dataset_episodes: ...}
    claims: {flagship: reskill, reference: spirl, ablations: {residual: reskill-no-residual}}  # optional

``claims`` says which rows the report's claims are about (rows of ``methods``; absent: by base method,
:mod:`reskill_bench.analysis.roles`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import pydantic
import yaml

from reskill_bench.checks import (MAX_EPISODES, MAX_THREADS, SEED_MAX, SeedInt, StepsInt, bounded_float, bounded_int,
                                  int_problem, label_problem)
from reskill_bench.analysis.roles import check_roles
from reskill_bench.errors import UserError, close_matches, unknown_name
from reskill_bench.methods import (ARTIFACT_PROFILES, ArtifactSettings, artifact_settings, get_method,
                                   registered_methods)
from reskill_bench.trial import TrialConfig, resolve
from reskill_bench.tasks import get_task, list_tasks



def _shipped_dir() -> Path:
    """The installed copy of the repository's ``sweeps/`` folder (package ``reskill_bench.sweep_specs``)."""
    from importlib import resources

    return Path(str(resources.files("reskill_bench.sweep_specs")))


#: a spec longer than this (after YAML aliases are expanded) is refused rather than validated for minutes
MAX_SPEC_VALUES = 100_000
MAX_SEEDS = 10_000


class _Strict(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)


def _seeds(value: Any) -> int | list[int]:
    """``seeds``: a count in [1, MAX_SEEDS] (seeds 0..n-1) or a non-empty list of distinct seeds in [0, 2**32)."""
    if isinstance(value, list):
        if not value:
            raise ValueError("must be a count or a non-empty list of seeds, got []")
        if len(value) > MAX_SEEDS:
            raise ValueError(f"lists {len(value)} seeds, at most {MAX_SEEDS}")
        for i, seed in enumerate(value):
            problem = int_problem(seed, 0, SEED_MAX)
            if problem:
                raise ValueError(f"[{i}] {problem}")
        dup = next((x for i, x in enumerate(value) if x in value[:i]), None)
        if dup is not None:
            raise ValueError(f"lists seed {dup} twice")
        return [int(x) for x in value]
    problem = int_problem(value, 1, MAX_SEEDS)
    if problem:
        raise ValueError(f"{problem} (a count of seeds; or a list such as [0, 3, 7])")
    return int(value)


Seeds = Annotated[int | list[int], pydantic.PlainValidator(_seeds, json_schema_input_type=int | list[int])]


class SweepMethod(_Strict):
    """A row of the results: a base method (default: the row's own name) with setting overrides."""

    method: str | None = None
    set: dict[str, Any] = pydantic.Field(default_factory=dict)


class Budget(_Strict):
    env_steps: StepsInt
    eval_every: StepsInt
    eval_episodes: bounded_int(1, 10**5) = 20  # type: ignore[valid-type]
    checkpoint_every: bounded_int(1, 10**6) = 1  # type: ignore[valid-type]


class Resources(_Strict):
    cpus_per_trial: bounded_int(1, MAX_THREADS) = 1  # type: ignore[valid-type]
    #: a trial that raises (or whose worker dies) is run again this many times before it is recorded failed
    max_retries: bounded_int(0, 100) = 1  # type: ignore[valid-type]


class ArtifactsEntry(_Strict):
    profile: str = "default"
    dataset_episodes: bounded_int(1, MAX_EPISODES) | None = None  # type: ignore[valid-type]
    dataset_workers: bounded_int(1, MAX_THREADS) | None = None  # type: ignore[valid-type]
    skill_epochs: bounded_int(1, 10**5) | None = None  # type: ignore[valid-type]
    seed: SeedInt | None = None
    episode_end: Literal["horizon", "success"] | None = None
    noise_period: bounded_float(1.0, 1e6) | None = None  # type: ignore[valid-type]


class ClaimAblations(_Strict):
    """The flagship's ablations by what they take away: row labels of ``methods``."""

    residual: str | None = None
    prior: str | None = None

    @pydantic.model_serializer(mode="wrap")
    def _named_only(self, handler):
        return {k: v for k, v in handler(self).items() if v is not None}


class Claims(_Strict):
    """Which rows the report's claims are about (``reskill_bench.analysis.roles``); a role left out is absent."""

    flagship: str | None = None
    reference: str | None = None
    ablations: ClaimAblations = ClaimAblations()

    @pydantic.model_serializer(mode="wrap")
    def _named_only(self, handler):  # sweep.yaml writes the roles given, as given
        return {k: v for k, v in handler(self).items() if v is not None and v != {}}


class SweepSpec(_Strict):
    name: str
    description: str = ""
    tasks: list[str] = pydantic.Field(min_length=1)
    methods: dict[str, SweepMethod | None] = pydantic.Field(min_length=1)
    seeds: Seeds = 1
    budget: Budget
    resources: Resources = Resources()
    artifacts: str | ArtifactsEntry = "default"
    claims: Claims | None = None

    @pydantic.model_serializer(mode="wrap")
    def _without_absent_claims(self, handler):  # a spec without the section resolves as it did before it
        data = handler(self)
        if self.claims is None:
            data.pop("claims", None)
        return data

    @pydantic.field_validator("claims")
    @classmethod
    def _claims_name_rows(cls, value: Claims | None, info: pydantic.ValidationInfo) -> Claims | None:
        methods = info.data.get("methods")
        if value is not None and methods is not None:  # without valid methods that error is reported
            named = {"flagship": value.flagship, "reference": value.reference,
                     "residual": value.ablations.residual, "prior": value.ablations.prior}
            check_roles({k: v for k, v in named.items() if v is not None}, methods)
        return value

    @pydantic.field_validator("artifacts", mode="before")
    @classmethod
    def _artifacts_shape(cls, value: Any) -> Any:
        if not isinstance(value, (str, dict, ArtifactsEntry)):
            raise ValueError(f"must be a profile name ({', '.join(ARTIFACT_PROFILES)}) or a mapping such as "
                             f"{{profile: small, dataset_episodes: 100}}, got {type(value).__name__} {value!r}"[:200])
        return value

    @pydantic.field_validator("name")
    @classmethod
    def _name_is_a_path_component(cls, value: str) -> str:
        problem = label_problem(value)  # it names the default results directory, results/<name>
        if problem:
            raise ValueError(problem)
        return value

    @pydantic.field_validator("tasks")
    @classmethod
    def _tasks_once(cls, value: list[str]) -> list[str]:
        for i, task in enumerate(value):
            if task in value[:i]:
                raise ValueError(f"lists task {task!r} twice (tasks[{value.index(task)}] and tasks[{i}])")
        return value

    @pydantic.field_validator("methods")
    @classmethod
    def _labels_are_path_components(cls, value: dict) -> dict:
        for label in value:
            problem = label_problem(label)  # each names a directory, runs/<task>/<label>/
            if problem:
                raise ValueError(f"label {problem}")
        return value

    def seed_list(self) -> list[int]:
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)

    def artifact_settings(self) -> ArtifactSettings:
        entry = ArtifactsEntry(profile=self.artifacts) if isinstance(self.artifacts, str) else self.artifacts
        if entry.profile not in ARTIFACT_PROFILES:
            raise unknown_name("artifact profile (artifacts.profile)", entry.profile, ARTIFACT_PROFILES)
        return artifact_settings(entry.profile, **{k: v for k, v in entry.model_dump().items() if k != "profile"})


@dataclass(frozen=True)
class Trial:
    """One expanded trial: where it goes and what it is."""

    task: str
    label: str  # the row name in the spec's `methods`
    seed: int
    config: TrialConfig
    config_hash: str

    @property
    def run_path(self) -> Path:
        return Path("runs") / self.task / self.label / f"seed-{self.seed}"


def resolve_spec_path(name: str | Path) -> Path:
    """A path as given if it is a file; else the shipped spec of that name (``ablations``, ``smoke.yaml``)."""
    path = Path(name)
    if path.is_file():
        return path
    if path.is_dir():
        raise UserError(f"sweep spec {str(name)!r} is a directory, not a spec file")
    stem = path.name if path.suffix in (".yaml", ".yml") else f"{path.name}.yaml"
    shipped = _shipped_dir() / stem
    if shipped.is_file():
        return shipped
    known = sorted(p.name for p in _shipped_dir().glob("*.yaml"))
    hint = close_matches(stem, known)
    raise UserError(f"no sweep spec {str(name)!r}: not a file here, nor a shipped spec"
                    + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")
                    + f" (shipped: {', '.join(known)})")


class UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key given twice in one mapping is an error (PyYAML keeps the
    last one silently, so a spec would mean something else than it reads)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)  # merge keys (<<) first, as the base class does
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:
                    continue  # an unhashable key: the base class reports it
                if first is not key_node:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r} (first at line {first.start_mark.line + 1})",
                        key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, UniqueKeyLoader.construct_mapping)


def _too_large(obj: Any, limit: int = MAX_SPEC_VALUES) -> bool:
    """Whether ``obj`` holds more than ``limit`` values counted through (aliases count each time)."""
    stack, n = [obj], 0
    while stack:
        x = stack.pop()
        n += 1
        if n > limit:
            return True
        if isinstance(x, dict):
            stack.extend(x.keys())
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)
    return False


def read_yaml(path: Path, what: str = "a sweep spec") -> Any:
    """A YAML file's contents, every failure one UserError line naming the file: unreadable, not UTF-8 text
    (binary, UTF-16), not valid YAML, a duplicate key, or too large once aliases are expanded."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UserError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not a UTF-8 text file (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                        f"{what} is YAML text") from None
    try:
        raw = yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506  (a SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise UserError(f"{path}: not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be {what}") from None
    if _too_large(raw):
        raise UserError(f"{path}: too large for {what} (over {MAX_SPEC_VALUES} values once YAML aliases are "
                        f"expanded)")
    return raw


def load_spec(name: str | Path) -> tuple[SweepSpec, Path]:
    """Parse and validate a sweep spec file (YAML loaded safely); errors name the key's path."""
    path = resolve_spec_path(name)
    raw = read_yaml(path)
    if not isinstance(raw, dict):
        kind = "empty" if raw is None else f"a {type(raw).__name__}"
        raise UserError(f"{path}: a sweep spec is a mapping (name, tasks, methods, seeds, budget, ...), "
                        f"this one is {kind}")
    try:
        spec = SweepSpec.model_validate(raw)
    except pydantic.ValidationError as exc:
        raise UserError(f"{path}: {_describe(exc)}") from None
    return spec, path


def _describe(exc: pydantic.ValidationError) -> str:
    errors = exc.errors()
    # A misspelt key also makes the real one "missing": name the misspelling, it is the cause. Otherwise
    # the deepest error: of a union (a profile name or a mapping) the branch the input was meant for.
    deepest = max(errors, key=lambda e: len(e["loc"]))
    err = next((e for e in errors if e["type"] == "extra_forbidden"), deepest)
    loc = ".".join(str(p) for p in err["loc"] if p not in ("SweepMethod", "ArtifactsEntry", "str", "int",
                                                             "list[int]", "function-after"))
    if err["type"] == "extra_forbidden":
        parent_fields = _fields_at(err["loc"][:-1])
        hint = close_matches(str(err["loc"][-1]), parent_fields) if parent_fields else []
        return (f"unknown key {loc!r}" + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")
                + (f" (allowed: {', '.join(parent_fields)})" if parent_fields else ""))
    if err["type"] == "missing":
        return f"missing key {loc!r}"
    msg = err["msg"].removeprefix("Value error, ")
    return " ".join(f"{loc}: {msg}".split())


def _fields_at(loc: tuple) -> list[str]:
    model: Any = SweepSpec
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            if part in ("SweepMethod",):
                model = SweepMethod
            elif part == "ArtifactsEntry":
                model = ArtifactsEntry
            continue
        ann = field.annotation
        models = (Budget, Resources, ArtifactsEntry, SweepMethod, Claims, ClaimAblations)
        model = next((m for m in models if m is ann or m in getattr(ann, "__args__", ())), None)
        if part == "methods":
            model = SweepMethod
    return sorted(getattr(model, "model_fields", {})) if model is not None else []


def expand(spec: SweepSpec) -> list[Trial]:
    """The trials of a spec (task-major, then method, then seed), every name and setting validated."""
    names: list[str] = []  # canonical: a variant's values as the registry writes them
    for i, task in enumerate(spec.tasks):
        if "@" not in task and task not in {t.name for t in list_tasks()}:
            raise unknown_name(f"task (tasks[{i}])", task, [t.name for t in list_tasks()])
        try:
            name = get_task(task).name
        except UserError as exc:
            raise UserError(f"tasks[{i}]: {exc}") from None
        if name in names:
            raise UserError(f"tasks[{i}]: {task!r} is the same task as tasks[{names.index(name)}] "
                            f"({spec.tasks[names.index(name)]!r})")
        names.append(name)
    settings = spec.artifact_settings()
    methods = registered_methods()
    trials = []
    for task in names:
        for label, entry in spec.methods.items():
            entry = entry or SweepMethod()
            base = entry.method or label
            where = f"methods.{label}.method" if entry.method else f"methods.{label}"
            if ":" not in base and base not in methods:
                raise unknown_name(f"method ({where})", base, methods)
            try:
                get_method(base)
            except UserError as exc:
                raise UserError(f"{where}: {exc}") from None
            for seed in spec.seed_list():
                config = TrialConfig(task=task, method=base, seed=seed, env_steps=spec.budget.env_steps,
                                     eval_every=spec.budget.eval_every, eval_episodes=spec.budget.eval_episodes,
                                     checkpoint_every=spec.budget.checkpoint_every, settings=dict(entry.set),
                                     artifacts=settings)
                try:
                    resolved = resolve(config)
                except UserError as exc:
                    raise UserError(f"methods.{label}.set: {exc}") from None
                try:  # what the trial needs must exist for its task (skills need a demonstration task)
                    resolved.artifacts()
                except UserError as exc:
                    raise UserError(f"methods.{label} on {task}: {exc}") from None
                trials.append(Trial(task, label, seed, config, resolved.hash))
    return trials


def trial_artifacts(trial: Trial):
    """The artifact specs a trial needs, by name (from its method)."""
    return resolve(trial.config).artifacts()


__all__ = ["SweepSpec", "Trial", "expand", "load_spec", "resolve_spec_path", "trial_artifacts", "get_method"]
