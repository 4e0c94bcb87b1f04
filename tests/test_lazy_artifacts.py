"""An artifact that exists is used as it is: nothing it was built from is rebuilt (a shipped skill model on a
fresh machine needs no dataset), and a record-only entry is built only when something that needs it is."""

from __future__ import annotations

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
    ident = {name: spec.identity() for name, spec in specs.items()}
    assert driver.needed_artifacts(["trial"], store) == {ident["data"], ident["model"]}
    resolve_artifacts({"model": specs["model"]}, store)
    assert driver.needed_artifacts(["trial"], store) == set()
    other = ArtifactStore(tmp_path / "other")  # the model alone, as after importing a shipped one
    other.import_artifact(store.export_artifact("skill-model", specs["model"].store_key(), tmp_path / "m.tar.gz"))
    assert driver.needed_artifacts(["trial"], other) == set()


def test_record_only_needs_a_key_from_its_params(tmp_path):
    spec = ArtifactSpec(kind="dataset", params={}, resolver=lambda store, deps: tmp_path).recorded()
    with pytest.raises(ValueError, match="record_only"):
        resolve_artifacts({"data": spec}, ArtifactStore(tmp_path / "store"))


def _stored_skill_model(store, dataset_key: str, config, data_hash: str = "ab" * 32):
    """A skill-model artifact as ``build_skill_model`` writes it (weights aside), trained on the store
    dataset ``dataset_key``."""
    params = build.artifact_params("reskill", data_hash, config)
    dataset_path = f"/elsewhere/cache/dataset/{dataset_key}/data.hdf5"  # the machine that trained it
    return store.build(build.KIND, params, lambda tmp: {"dataset_path": dataset_path, "dataset_sha256": data_hash},
                       build.RECIPE_VERSION)


def test_reskill_finds_a_shipped_skill_model_without_its_dataset(tmp_path, monkeypatch):
    import reskill_bench.data.collect as collect

    def no_collection(*args, **kwargs):
        raise AssertionError("the dataset was collected although its skill model is in the store")

    monkeypatch.setattr(collect, "collect_dataset", no_collection)
    method, task, settings = get_method("reskill"), get_task("fetch-slippery-push"), ARTIFACT_PROFILES["default"]
    config = method.make_config({})
    specs = method.artifacts(task, config, settings)
    store = ArtifactStore(tmp_path / "store")
    assert not specs["skill_model"].exists(store)
    skills = profile_skill_config(config.skills, settings)
    other = _stored_skill_model(store, "0123456789abcdef", skills, "cd" * 32)  # another dataset: not this one
    assert not specs["skill_model"].exists(store)
    wanted = _stored_skill_model(store, specs["dataset"].store_key(), skills)
    assert other != wanted and specs["skill_model"].exists(store) and not specs["dataset"].exists(store)
    paths = resolve_artifacts(specs, store)
    assert paths["skill_model"] == wanted
    assert paths["dataset"] == store.path("dataset", specs["dataset"].store_key())  # where it would be


def test_a_skill_model_of_another_config_is_not_found(tmp_path):
    import dataclasses

    store = ArtifactStore(tmp_path / "store")
    skills = profile_skill_config(get_method("reskill").make_config({}).skills, ARTIFACT_PROFILES["default"])
    _stored_skill_model(store, "0123456789abcdef", dataclasses.replace(skills, beta=skills.beta * 10))
    assert build.find_skill_model(store, None, "0123456789abcdef", skills) is None
    _stored_skill_model(store, "0123456789abcdef", skills)
    assert build.find_skill_model(store, None, "0123456789abcdef", skills) is not None
    assert build.find_skill_model(store, None, None, skills) is None
