"""Rollout videos and skill filmstrips: files, frames, the drawn success flag, and that a video plays a run's
policy exactly as evaluation does. Rendering tests skip (with the reason) where no GL backend works."""

from __future__ import annotations

import ctypes.util
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from reskill_bench import policies, render
from reskill_bench.cli import main
from reskill_bench.runner import TrialConfig, run_trial

TASK = "fetch-push-control"  # its push demonstrator succeeds on the first evaluation seeds
SIZE = 64


@pytest.fixture(scope="module")
def gl() -> str:
    try:
        return render.ensure_gl()
    except render.NoGLBackend as exc:
        pytest.skip(f"no GL backend renders here ({exc})")


def _gif_frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        assert im.format == "GIF"
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")))
    return frames


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_no_gl_backend_is_one_line_naming_the_package(monkeypatch, capsys):
    monkeypatch.setattr(render, "_chosen", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)  # restored after the test, as MUJOCO_GL is
    monkeypatch.setattr(render, "_library_present", lambda backend: False)
    assert main(["render", "--method", "scripted", "--task", TASK]) == 2
    assert "libosmesa6" in _one_line_error(capsys)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(render, "_probe", lambda backend: (False, "eglInitialize failed"))
    assert main(["render", "--method", "scripted", "--task", TASK]) == 2
    err = _one_line_error(capsys)
    assert "MUJOCO_GL=egl" in err and "eglInitialize failed" in err and "libosmesa6" in err
    # A MUJOCO_GL that fails (robosuite sets egl on import) gives way to one that works, with a note;
    # unless PyOpenGL is imported already (MUJOCO_GL set before mujoco was): its platform is then fixed.
    monkeypatch.setattr(render, "_library_present", lambda backend: backend == "osmesa")
    monkeypatch.setattr(render, "_probe", lambda backend: (backend == "osmesa", "no EGL device"))
    if "OpenGL" in sys.modules:
        with pytest.raises(render.NoGLBackend, match="MUJOCO_GL=egl cannot render here"):
            render.ensure_gl()
    else:
        assert render.ensure_gl() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
        assert os.environ["PYOPENGL_PLATFORM"] == "osmesa" and "no EGL device" in capsys.readouterr().err


def test_bad_arguments_exit_2(tmp_path, capsys):
    assert main(["render", "--method", "scripted", "--task", TASK, "--out", str(tmp_path / "x.avi")]) == 2
    assert ".gif or .mp4" in _one_line_error(capsys)
    assert main(["render"]) == 2
    assert "RUN_DIR" in _one_line_error(capsys)
    assert main(["render", str(tmp_path)]) == 2
    assert "config.json" in _one_line_error(capsys)


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is None, reason="OSMesa (libosmesa6) is not installed")
def test_mujoco_gl_osmesa_does_not_crash_torch():
    # Mesa loaded before torch's triton segfaults at the first optimizer; the package imports triton first.
    pytest.importorskip("triton")
    code = "import reskill_bench, torch; torch.optim.Adam([torch.zeros(1, requires_grad=True)]); print('ok')"
    r = subprocess.run([sys.executable, "-c", code], env={**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", (r.returncode, r.stderr[-500:])


def test_flag_follows_success_step_by_step(gl, tmp_path):
    policy = policies.policy_for_method("scripted", TASK)
    env = render.make_render_env(policy.task, SIZE, SIZE)
    try:
        [clip] = render.play(policy.agent, env, 1, width=SIZE, height=SIZE)
    finally:
        render.close_render_env(env)
    assert len(clip.frames) == len(clip.successes) + 1 == policy.task.horizon + 1
    assert clip.success and not all(clip.successes), "the demonstrator should succeed after some steps"
    frames = np.asarray(clip.frames)
    assert frames.shape == (len(clip.frames), SIZE, SIZE, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 10 and np.abs(frames[0].astype(int) - frames[-1]).mean() > 0.5  # a scene, moving
    drawn = [render.read_flag(f) for f in clip.frames]
    assert drawn == [False] + clip.successes
    # The flag survives GIF palettes; the file holds every frame at the requested size.
    gif = tmp_path / "one.gif"
    assert render.write_video(gif, [clip], fps=25) == len(clip.frames)
    back = _gif_frames(gif)
    assert len(back) == len(clip.frames) and back[0].shape == (SIZE, SIZE, 3)
    assert [render.read_flag(f) for f in back] == drawn


def test_render_scripted_run_dir_plays_like_evaluation(gl, tmp_path, capsys):
    # A noisy demonstrator: its episodes differ by seed and episode index, so only the evaluation's exact
    # sequence (seeds EVAL_SEED_BASE + i, reset_episode before each) reproduces the run's figures.
    run_dir = tmp_path / "scripted-run"
    trial = TrialConfig(task=TASK, method="scripted", env_steps=1, eval_every=1, eval_episodes=3,
                        settings={"noise": 0.5})
    summary = run_trial(trial, run_dir, progress=False)
    row = (run_dir / "metrics.csv").read_text().splitlines()
    header, last = row[0].split(","), row[-1].split(",")
    expected_return = float(last[header.index("return_mean")])

    policy = policies.policy_from_run(run_dir)
    env = render.make_render_env(policy.task, SIZE, SIZE)
    try:
        clips = render.play(policy.agent, env, 3, width=SIZE, height=SIZE)
    finally:
        render.close_render_env(env)
    assert np.mean([c.success for c in clips]) == summary["final_success_rate"]
    assert np.mean([c.ret for c in clips]) == pytest.approx(expected_return, abs=1e-9)

    out = tmp_path / "scripted.gif"
    assert main(["render", str(run_dir), "--episodes", "1", "--size", str(SIZE), "--out", str(out),
                 "--no-progress"]) == 0
    assert "1 evaluation episode(s)" in capsys.readouterr().out
    frames = _gif_frames(out)
    assert len(frames) == len(clips[0].frames)


def test_render_trained_run_loads_its_final_checkpoint(gl, tmp_path, capsys):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    run_dir = tmp_path / "ppo-run"
    trial = TrialConfig(task=TASK, method="ppo", env_steps=256, eval_every=256, eval_episodes=1,
                        settings={"n_steps": 128, "batch_size": 64, "n_epochs": 1, "net_arch": [16]})
    summary = run_trial(trial, run_dir, progress=False)
    policy = policies.policy_from_run(run_dir)
    assert policy.env_steps == summary["env_steps"] >= 256 and not policy.note
    # The loaded weights are the trained ones, not a fresh agent's.
    from reskill_bench.runner import resolve_config, seed_everything

    task, method, config, _ = resolve_config(trial)
    seed_everything(0)
    fresh = method.build_agent(task, config, 0, {}, lambda: task.make())
    obs, _ = task.make().reset(seed=1)
    assert not np.allclose(policy.agent.act(obs, deterministic=True), fresh.act(obs, deterministic=True))

    # A moved run directory still finds its checkpoint (named by the old path) by config hash and last row.
    moved = tmp_path / "moved" / "ppo-run"
    shutil.copytree(run_dir, moved)
    assert policies.policy_from_run(moved).env_steps == summary["env_steps"]

    out = tmp_path / "ppo.mp4"
    assert main(["render", str(run_dir), "--episodes", "1", "--size", str(SIZE), "--out", str(out),
                 "--no-progress"]) == 0
    assert f"at {summary['env_steps']} env steps" in capsys.readouterr().out
    reader = imageio.get_reader(out, format="FFMPEG")
    try:
        hold = round(render.HOLD_S * 25)
        assert reader.count_frames() == task.horizon + 1 + hold
        assert reader.get_meta_data()["size"] == (SIZE, SIZE)
        assert np.asarray(reader.get_data(0)).std() > 10
    finally:
        reader.close()


def _untrained_skill_model(tmp_path):
    from reskill_bench.reskill.model import SkillModel, save_skill_model
    from reskill_bench.reskill.skill_config import PAPER
    from reskill_bench.tasks import get_task

    torch.manual_seed(0)
    spec = get_task(TASK)
    return save_skill_model(SkillModel(PAPER, spec.skill_state_dim, spec.action_dim), tmp_path / "m.pt")


def test_skills_eval_filmstrip_writes_a_png(tmp_path, capsys):
    model = _untrained_skill_model(tmp_path)
    png = tmp_path / "fs" / "filmstrip.png"
    assert main(["skills-eval", str(model), "--task", TASK, "--samples", "1", "--skills-per-episode", "1",
                 "--fidelity-episodes", "0", "--filmstrip", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fs = out["filmstrip"]
    assert fs["filmstrip"] == str(png) and fs["executions"] == 15
    assert 0 <= fs["moved"]["prior"] <= 15 and 0 <= fs["moved"]["isotropic"] <= 15
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 300 and im.size[1] > 600
        assert np.asarray(im.convert("L")).std() > 5
    assert main(["skills-eval", str(model), "--task", TASK, "--filmstrip", str(tmp_path / "f.jpg")]) == 2
    assert ".png" in _one_line_error(capsys)
    assert main(["skills-eval", str(model), "--task", TASK, "--filmstrip-video", str(tmp_path / "f.gif")]) == 2
    assert "--filmstrip" in _one_line_error(capsys)


def test_filmstrip_paths_share_their_start_and_video_frames(gl, tmp_path):
    from reskill_bench.reskill.model import load_skill_model
    from reskill_bench.reskill.filmstrip import collect_paths, write_filmstrip
    from reskill_bench.tasks import get_task

    model = load_skill_model(_untrained_skill_model(tmp_path))
    env = get_task(TASK).make()
    try:
        [start] = collect_paths(model, env, starts=1, k=3, skills=2)
    finally:
        env.close()
    for source in ("prior", "isotropic"):
        paths = start.paths[source]
        assert len(paths) == 3 and all(p.ee.shape == p.obj.shape == (2 * model.horizon + 1, 3) for p in paths)
        assert all(np.allclose(p.ee[0], paths[0].ee[0]) and np.allclose(p.obj[0], paths[0].obj[0]) for p in paths)
        assert not np.allclose(paths[0].ee, paths[1].ee)  # a fresh z per draw
    r = write_filmstrip(model, TASK, tmp_path / "f.png", starts=1, k=2, skills=1, video=tmp_path / "f.gif",
                        video_size=SIZE)
    frames = _gif_frames(tmp_path / "f.gif")
    assert r["video_frames"] == len(frames) == 2 * (model.horizon + 1)
    assert frames[0].shape == (SIZE, 2 * SIZE, 3)


def test_report_embeds_a_filmstrip_saved_beside_the_sweep(tmp_path):
    from test_report import make_sweep

    from reskill_bench.analysis.report import build_report, filmstrip_files

    sweep = make_sweep(tmp_path / "sweep")
    files = {"tables/main.md": b"# table\n"}
    assert filmstrip_files([sweep], files) == {} and files == {"tables/main.md": b"# table\n"}
    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(sweep / "filmstrip.png")
    build_report(sweep, tmp_path / "out")
    copied = tmp_path / "out" / "plots" / "filmstrip.png"
    assert copied.read_bytes() == (sweep / "filmstrip.png").read_bytes()
    assert "![filmstrip](../plots/filmstrip.png)" in (tmp_path / "out" / "tables" / "main.md").read_text()
