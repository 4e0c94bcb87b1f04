"""An artifact that exists is used as it is: nothing it was built from is rebuilt (a shipped skill model on a
fresh machine needs no dataset), and a record-only entry is built only when something that needs it is."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from reskill_bench.methods import ARTIFACT_PROFILES, ArtifactSpec, get_method
from reskill_bench.reskill import build, profile_skill_config
from reskill_bench.runner import resolve_artifacts
from reskill_bench.store import ArtifactStore
from reskill_bench.sweep import driver
from reskill_bench.tasks import get_task


def _specs(calls: list[str]) -> dict[str, ArtifactSpec]:
    """A method's artifacts in miniature: a dataset (record-only at the top) and a model built from it."""

    def build_data(out, deps):
        calls.append("data")
        (out / "data.bin").write_bytes(b"demos")

    def build_model(out, deps):
        calls.append("model")
        (out / "model.bin").write_bytes((deps["data"] / "data.bin").read_bytes() + b" -> weights")

    data = ArtifactSpec(kind="dataset", params={"task": "t", "episodes": 3}, build=build_data)
    model = ArtifactSpec(kind="skill-model", params={"lr": 1e-3}, deps={"data": data}, build=build_model)
    return {"data": data.recorded(), "model": model}


def test_what_is_missing_is_built_with_what_it_needs(tmp_path):
    calls: list[str] = []
    store = ArtifactStore(tmp_path / "store")
    paths = resolve_artifacts(_specs(calls), store)
    assert calls == ["data", "model"]
    assert (paths["model"] / "model.bin").read_bytes() == b"demos -> weights"
    assert paths["data"] == store.path("dataset", _specs([])["data"].store_key()) and paths["data"].is_dir()
    assert resolve_artifacts(_specs(calls), store) == paths and calls == ["data", "model"]  # built once


def test_a_shipped_model_needs_no_dataset(tmp_path):
    calls: list[str] = []
    built = ArtifactStore(tmp_path / "built")
    resolve_artifacts(_specs(calls), built)
    model = _specs([])["model"]
    archive = built.export_artifact("skill-model", model.store_key(), tmp_path / "model.tar.gz")
    fresh = ArtifactStore(tmp_path / "fresh")
    fresh.import_artifact(archive)
    calls.clear()
    paths = resolve_artifacts(_specs(calls), fresh)
    assert calls == []  # neither rebuilt nor re-collected
    assert paths["model"] == fresh.path("skill-model", model.store_key())
    # the record-only dataset is given where it would live, so the trial still records its key
    assert paths["data"] == fresh.path("dataset", _specs([])["data"].store_key()) and not paths["data"].exists()


def test_the_sweep_builds_only_what_a_missing_artifact_needs(tmp_path, monkeypatch):
    calls: list[str] = []
    store = ArtifactStore(tmp_path / "store")
    specs = _specs(calls)
    monkeypatch.setattr(driver, "trial_artifacts", lambda t: specs)
    ident = {name: spec.store_key() for name, spec in specs.items()}
    assert driver.needed_artifacts(["trial"], store) == {ident["data"], ident["model"]}
    resolve_artifacts({"model": specs["model"]}, store)
    assert driver.needed_artifacts(["trial"], store) == set()
    other = ArtifactStore(tmp_path / "other")  # the model alone, as after importing a shipped one
    other.import_artifact(store.export_artifact("skill-model", specs["model"].store_key(), tmp_path / "m.tar.gz"))
    assert driver.needed_artifacts(["trial"], other) == set()


class _InlineRay:
    """Ray's ``remote``/``get`` as the artifact builds use them, run in this process at submission."""

    def remote(self, **options):
        class Task:
            def __init__(self, fn):
                self.fn = fn

            def options(self, **kw):
                return self

            def remote(self, *args):
                return self.fn(*args)

        return Task

    def get(self, ref):
        return ref


def test_the_sweep_builds_a_recorded_dataset_before_the_models_that_need_it(tmp_path, monkeypatch):
    """Two methods' models from one dataset that each method also records: the dataset's level builds it
    (its users, built in parallel on Ray, would otherwise each collect it at once and collide)."""
    events: list[str] = []
    specs = _specs(events)
    model = specs["model"]
    other = ArtifactSpec(kind="bc-policy", params={"epochs": 1}, deps=model.deps, build=model.build)
    monkeypatch.setattr(driver, "trial_artifacts", lambda t: {"data": specs["data"], "model": model}
                        if t.run_path == "a" else {"data": specs["data"], "policy": other})
    monkeypatch.setenv("RESKILL_BENCH_CACHE", str(tmp_path))  # the build sets it: restored after the test
    store = ArtifactStore(tmp_path / "store")
    result = driver.SweepResult(total=2)
    trials = [SimpleNamespace(run_path="a"), SimpleNamespace(run_path="b")]
    failed = driver._build_artifacts(_InlineRay(), trials, store, tmp_path / "store", result, events.append)
    assert failed == {} and result.artifacts_built == 3
    assert events == ["building 1 artifact(s): dataset(t)", "data",
                      "building 2 artifact(s): skill-model(t), bc-policy(t)", "model", "model"]


def _stored_skill_model(store, spec: ArtifactSpec, **extras):
    """A skill-model artifact in the store as ``spec`` would build it (weights aside)."""
    return store.build(spec.kind, spec.key_params(), lambda tmp: extras, spec.version)


def _reskill_specs():
    method, task, settings = get_method("reskill"), get_task("fetch-slippery-push"), ARTIFACT_PROFILES["default"]
    config = method.make_config({})
    return method.artifacts(task, config, settings), profile_skill_config(config.skills, settings)


def test_reskill_finds_a_shipped_skill_model_without_its_dataset(tmp_path, monkeypatch):
    import dataclasses

    import reskill_bench.data.collect as collect

    def no_collection(*args, **kwargs):
        raise AssertionError("the dataset was collected although its skill model is in the store")

    monkeypatch.setattr(collect, "_collect_to", no_collection)
    specs, skills = _reskill_specs()
    store = ArtifactStore(tmp_path / "store")
    assert not specs["skill_model"].exists(store)
    other = build.skill_model_spec(specs["dataset"], dataclasses.replace(skills, beta=skills.beta * 10))
    _stored_skill_model(store, other)  # another config: not this one
    assert not specs["skill_model"].exists(store)
    wanted = _stored_skill_model(store, specs["skill_model"])
    assert specs["skill_model"].exists(store) and not specs["dataset"].exists(store)
    paths = resolve_artifacts(specs, store)
    assert paths["skill_model"] == wanted
    assert paths["dataset"] == store.path("dataset", specs["dataset"].store_key()) / "data.hdf5"  # where it would be


def _version2_model(store, dataset_key: str, skills, data_hash: str = "ab" * 32):
    """A skill model as recipe 2 stored it: keyed by its dataset's sha256, trained on store dataset ``dataset_key``."""
    params = {"model": "reskill", "dataset_sha256": data_hash, "config": skills.to_dict()}

    def files(tmp):
        for name in (build.MODEL_FILE, "metrics.csv", "config.json"):
            (tmp / name).write_text(f"{name} of {data_hash}")
        return {"dataset_path": f"/elsewhere/cache/dataset/{dataset_key}/data.hdf5", "dataset_sha256": data_hash}

    return store.build(build.KIND, params, files, 2)


def test_a_recipe_2_model_of_the_same_dataset_and_config_is_adopted_not_retrained(tmp_path, monkeypatch):
    import json

    import reskill_bench.data.collect as collect

    def fake_collection(params, dest, *args, **kwargs):
        dest.write_bytes(b"demos")
        return {"episodes": 1, "success_rate": 1.0, "total_steps": 1}

    def no_training(*args, **kwargs):
        raise AssertionError("trained although a recipe-2 model of the same training is in the store")

    monkeypatch.setattr(collect, "_collect_to", fake_collection)
    monkeypatch.setattr(build, "train_into", no_training)
    specs, skills = _reskill_specs()
    store = ArtifactStore(tmp_path / "store")
    _version2_model(store, "0123456789abcdef", skills, "cd" * 32)  # another dataset
    old = _version2_model(store, specs["dataset"].store_key(), skills)
    path = resolve_artifacts(specs, store)["skill_model"]
    assert path == store.path(build.KIND, specs["skill_model"].store_key()) != old
    assert (path / build.MODEL_FILE).read_text() == (old / build.MODEL_FILE).read_text()
    manifest = json.loads((path / "ARTIFACT.json").read_text())
    assert manifest["version"] == 3 and manifest["adopted_from"] == f"skill-model/{old.name} (version 2)"
    assert manifest["dataset_sha256"] == "ab" * 32


def test_a_dataset_file_names_its_own_store_entry(tmp_path):
    from reskill_bench.data import collect_dataset
    from reskill_bench.data.collect import dataset_file_spec
    from reskill_bench.errors import UserError

    store = ArtifactStore(tmp_path / "store")
    stored = collect_dataset("fetch-place-multigoal", 3, seed=0, store=store, progress=False)
    apart = collect_dataset("fetch-place-multigoal", 3, seed=0, out=tmp_path / "d.hdf5", progress=False)
    assert dataset_file_spec(stored).store_key() == dataset_file_spec(apart).store_key() == stored.parent.name
    with pytest.raises(UserError, match="dataset not found"):
        dataset_file_spec(tmp_path / "missing.hdf5")

    def edited(change) -> Path:
        import json
        import shutil

        import h5py

        copy = tmp_path / f"edited-{len(list(tmp_path.glob('edited-*')))}.hdf5"
        shutil.copy(apart, copy)
        with h5py.File(copy, "r+") as f:
            md = json.loads(f.attrs["metadata"])
            change(md)
            f.attrs["metadata"] = json.dumps(md)
        return copy

    with pytest.raises(UserError, match="does not record the parameters"):
        dataset_file_spec(edited(lambda md: md.pop("params_key")))
    with pytest.raises(UserError, match="its metadata has been changed"):
        dataset_file_spec(edited(lambda md: md.update(seed=7)))


def test_loading_a_run_needs_its_model_not_the_dataset_it_only_records(tmp_path):
    """What `render` and `policy_from_run` do (build with require_built): a store holding the shipped model
    is enough; one without it is a clear error that names what is missing, and builds nothing."""
    from reskill_bench.errors import UserError
    from reskill_bench.trial import build as build_trial

    calls: list[str] = []
    specs = _specs(calls)
    method = SimpleNamespace(build_agent=lambda task, config, seed, artifacts, env_fn: dict(artifacts))
    trial = SimpleNamespace(artifacts=lambda: specs, config=SimpleNamespace(seed=0, method="toy"), task=None,
                            method=method, method_config=None)
    empty = ArtifactStore(tmp_path / "empty")
    with pytest.raises(UserError, match=r"needs artifact\(s\) model that are not in the store.*artifacts import"):
        build_trial(trial, empty, require_built=True)
    assert calls == [] and empty.list("skill-model") == empty.list("dataset") == []
    shipped = ArtifactStore(tmp_path / "shipped")
    resolve_artifacts(_specs([]), ArtifactStore(tmp_path / "built"))
    shipped.import_artifact(ArtifactStore(tmp_path / "built").export_artifact(
        "skill-model", specs["model"].store_key(), tmp_path / "m.tar.gz"))
    agent = build_trial(trial, shipped, require_built=True).agent
    assert agent["model"] == shipped.path("skill-model", specs["model"].store_key()) and calls == []
    assert not agent["data"].exists()  # recorded where it would be, never built
