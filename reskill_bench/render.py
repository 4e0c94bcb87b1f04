"""Rollout videos: a run's final policy (or a task's demonstrators) played on evaluation seeds, on frames.

The pieces, each usable alone:

* :func:`ensure_gl` picks an OpenGL backend for MuJoCo's offscreen renderer (``MUJOCO_GL``) and proves it
  works in a throw-away subprocess, so a machine without one gets a one-line :class:`NoGLBackend` (a
  ``UserError``) naming the package that provides one instead of a crash deep in PyOpenGL. Headless Linux
  needs OSMesa (Debian/Ubuntu: ``apt-get install libosmesa6``; ``MUJOCO_GL=osmesa``) or a driver's EGL.
* :mod:`reskill_bench.policies` rebuilds the agent to play: a run directory's, with its final checkpoint,
  or an evaluation-only method's.
* :func:`play` runs episodes exactly as :func:`reskill_bench.runner.evaluate` does (seeds
  ``EVAL_SEED_BASE + i``, ``reset_episode``, deterministic actions, success = ``is_success`` at the last
  step) and renders a frame after the reset and after every step, with the step and the success flag drawn.
* :func:`write_video` writes the frames as a GIF (pillow) or an MP4 (imageio's ffmpeg).

Rendering writes nothing outside the output file and the harness's cache: :func:`ensure_gl` points the GL
drivers' on-disk shader caches into the cache root (:func:`keep_shader_caches_in`) before any GL library
makes a context.

The success flag is a solid box in the top-right corner (:func:`flag_box`): green while ``is_success`` holds
at that step, red otherwise; :func:`read_flag` reads it back from a frame (the tests use it).
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reskill_bench.errors import UserError

#: tried in this order when MUJOCO_GL is unset: OSMesa renders in software anywhere it is installed
BACKENDS = ("osmesa", "egl", "glfw")
GL_HINT = ("install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) and set MUJOCO_GL=osmesa, "
           "or set MUJOCO_GL=egl where a GPU driver provides EGL")
SUCCESS_RGB = (40, 200, 70)
FAIL_RGB = (215, 45, 45)
VIDEO_SUFFIXES = (".gif", ".mp4")
#: a closer view of the Fetch table than Gymnasium-Robotics' default (2.5 m away), so the block and goal show
FETCH_CAMERA = {"distance": 1.8, "azimuth": 150.0, "elevation": -30.0, "lookat": (1.3, 0.75, 0.45)}
#: how long the last frame of each episode stays on screen, so its flag can be read
HOLD_S = 0.6

_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><light pos='0 0 1'/><geom size='.1'/></worldbody></mujoco>")
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
assert r.render().shape == (16, 16, 3)
r.close()
"""


#: the variables that place (or turn off) the GL drivers' shader caches: Mesa's (current and legacy names)
#: and NVIDIA's; any of them set by the user leaves that driver's cache where the user put it
MESA_CACHE_VARS = ("MESA_SHADER_CACHE_DIR", "MESA_GLSL_CACHE_DIR", "MESA_SHADER_CACHE_DISABLE",
                   "MESA_GLSL_CACHE_DISABLE")
NVIDIA_CACHE_VARS = ("__GL_SHADER_DISK_CACHE_PATH", "__GL_SHADER_DISK_CACHE")


def keep_shader_caches_in(root: Path, env: dict[str, str] | None = None) -> None:
    """Point the GL drivers' shader caches under ``root`` in ``env`` (default ``os.environ``), for every
    process that renders after it (this one, and the probe subprocesses that inherit it).

    Mesa (OSMesa, EGL's llvmpipe) otherwise writes ``mesa_shader_cache/`` under ``$XDG_CACHE_HOME`` or under
    the *login account's* home from the password database, not ``$HOME``; NVIDIA's driver writes
    ``~/.nv/GLCache``. The drivers read these variables when they create a context, so setting them before
    the first frame is early enough even where the library is already loaded. The directories are made here
    (Mesa does not make a missing parent: it says so on stderr and caches nothing); where they cannot be,
    the caches are turned off instead."""
    env = os.environ if env is None else env
    for names, target, place, off in (
            (MESA_CACHE_VARS, root / "mesa_shader_cache", ("MESA_SHADER_CACHE_DIR", "MESA_GLSL_CACHE_DIR"),
             {"MESA_SHADER_CACHE_DISABLE": "true", "MESA_GLSL_CACHE_DISABLE": "true"}),
            (NVIDIA_CACHE_VARS, root / "nvidia_shader_cache", ("__GL_SHADER_DISK_CACHE_PATH",),
             {"__GL_SHADER_DISK_CACHE": "0"})):
        if any(v in env for v in names):
            continue
        try:
            target.mkdir(parents=True, exist_ok=True)
            env.update(dict.fromkeys(place, str(target)))
        except OSError:
            env.update(off)


class NoGLBackend(UserError):
    """No OpenGL backend renders on this machine."""


_chosen: str | None = None


def _library_present(backend: str) -> bool:
    """A cheap first test before the subprocess probe: the backend's library (or display) is there."""
    if backend == "osmesa":
        return ctypes.util.find_library("OSMesa") is not None
    if backend == "egl":
        return ctypes.util.find_library("EGL") is not None
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _gl_env(backend: str) -> dict[str, str]:
    """The environment that selects ``backend``: MuJoCo insists that PYOPENGL_PLATFORM matches it (robosuite,
    once imported, leaves MUJOCO_GL=egl and PYOPENGL_PLATFORM=egl behind in ``os.environ``)."""
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend == "glfw":
        env.pop("PYOPENGL_PLATFORM", None)
    else:
        env["PYOPENGL_PLATFORM"] = backend
    return env


def _probe(backend: str, timeout_s: float = 60.0) -> tuple[bool, str]:
    """Whether MuJoCo renders a 16x16 frame with ``backend``, in a subprocess (a failed GL backend can leave
    PyOpenGL unusable for the rest of a process); the failure's last line otherwise."""
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=_gl_env(backend), capture_output=True, text=True,
                           timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False, f"no frame within {timeout_s:g} s"
    if r.returncode == 0:
        return True, ""
    lines = [ln.strip() for ln in (r.stderr or r.stdout).splitlines() if ln.strip()]
    return False, (lines[-1] if lines else f"exit status {r.returncode}")[:160]


def _load_triton_first() -> None:
    """Import torch's triton (if installed) before this process loads Mesa: both bring an LLVM, and triton
    loaded second segfaults the process (torch imports it with the first optimizer). Where Mesa is already
    loaded (MUJOCO_GL set when mujoco was imported), ``reskill_bench/__init__`` has done this already."""
    import importlib.util

    if "triton" in sys.modules or any(m in sys.modules for m in ("OpenGL.platform.osmesa", "OpenGL.platform.egl")):
        return
    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


def ensure_gl() -> str:
    """The OpenGL backend this process renders with, set in ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``).

    ``MUJOCO_GL``, when set, is tried first; then :data:`BACKENDS` in order, skipping those whose library is
    absent (a set ``MUJOCO_GL`` that fails is replaced with a note on stderr, unless PyOpenGL is already
    imported: its platform is then fixed for the process). Gymnasium's MuJoCo renderer reads ``MUJOCO_GL``
    when it creates its context and PyOpenGL reads ``PYOPENGL_PLATFORM`` when first imported, so setting
    them here, before any env renders, is early enough even though ``mujoco`` itself is already imported.
    The drivers' shader caches go under the harness's cache first (:func:`keep_shader_caches_in`).
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    from reskill_bench.store import default_root

    keep_shader_caches_in(default_root().absolute())
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    candidates = [wanted] if wanted else []
    if not (wanted and "OpenGL" in sys.modules):
        candidates += [b for b in BACKENDS if b != wanted and _library_present(b)]
    failures = []
    for backend in candidates:
        ok, why = _probe(backend)
        if ok:
            if failures:
                print(f"reskill-bench: note: {failures[0]}; rendering with MUJOCO_GL={backend}", file=sys.stderr)
            _load_triton_first()
            env = _gl_env(backend)
            os.environ["MUJOCO_GL"] = backend
            if "PYOPENGL_PLATFORM" in env:
                os.environ["PYOPENGL_PLATFORM"] = env["PYOPENGL_PLATFORM"]
            else:
                os.environ.pop("PYOPENGL_PLATFORM", None)
            _chosen = backend
            return backend
        failures.append(f"MUJOCO_GL={backend} cannot render here ({why})" if backend == wanted
                        else f"{backend}: {why}")
    if wanted:
        raise NoGLBackend(f"{'; '.join(failures)}; {GL_HINT}")
    tried = f" (tried {'; '.join(failures)})" if failures else " (no OSMesa or EGL library, no display)"
    raise NoGLBackend(f"no OpenGL backend can render on this machine{tried}; {GL_HINT}")


# ------------------------------------------------------------------------------------------------------
# Frames
# ------------------------------------------------------------------------------------------------------
def _band_height(height: int) -> int:
    return max(10, height // 12)


def flag_box(width: int, height: int) -> tuple[int, int, int, int]:
    """The success flag's box ``(x0, y0, x1, y1)`` (inclusive-exclusive) on a ``width x height`` frame."""
    band = _band_height(height)
    pad = max(1, band // 6)
    return width - pad - 2 * band, pad, width - pad, band - pad


def read_flag(frame: np.ndarray) -> bool | None:
    """The success flag drawn on ``frame``: True (green), False (red), or None if neither is there."""
    x0, y0, x1, y1 = flag_box(frame.shape[1], frame.shape[0])
    rgb = frame[(y0 + y1) // 2, (x0 + x1) // 2, :3].astype(int)
    for value, colour in ((True, SUCCESS_RGB), (False, FAIL_RGB)):
        if np.abs(rgb - np.asarray(colour)).max() <= 40:  # slack for GIF palettes and video compression
            return value
    return None


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pillow < 10.1: one bitmap size
        return ImageFont.load_default()


def annotate(frame: np.ndarray, text: str, success: bool) -> np.ndarray:
    """``frame`` with a dark band on top holding ``text`` (left) and the success flag (right)."""
    from PIL import Image, ImageDraw

    h, w = frame.shape[:2]
    band = _band_height(h)
    out = np.array(frame[..., :3], dtype=np.uint8, copy=True)
    out[:band] = (out[:band].astype(np.uint16) * 2 // 7).astype(np.uint8)  # darkened, so text reads on any scene
    img = Image.fromarray(out)
    draw = ImageDraw.Draw(img)
    x0, y0, x1, y1 = flag_box(w, h)
    draw.text((max(1, band // 5), max(0, band // 10)), text, fill=(255, 255, 255), font=_font(max(8, band - 3)))
    draw.rectangle((x0, y0, x1 - 1, y1 - 1), fill=SUCCESS_RGB if success else FAIL_RGB)  # over long text
    return np.asarray(img)


# ------------------------------------------------------------------------------------------------------
# Episodes
# ------------------------------------------------------------------------------------------------------
@dataclass
class EpisodeClip:
    """One rendered episode: the frames (after the reset and after each step) and what evaluation records."""

    seed: int
    frames: list[np.ndarray] = field(default_factory=list)
    #: ``is_success`` after each step
    successes: list[bool] = field(default_factory=list)
    ret: float = 0.0

    @property
    def success(self) -> bool:
        """The harness's rule: ``is_success`` at the last step."""
        return bool(self.successes and self.successes[-1])


def make_render_env(task, width: int, height: int):
    """``task``'s env rendering ``rgb_array`` frames of ``width x height`` (a UserError if it cannot render)."""
    kwargs: dict[str, Any] = {"width": width, "height": height}
    if task.suite == "fetch":
        kwargs["default_camera_config"] = {k: np.asarray(v) if k == "lookat" else v for k, v in FETCH_CAMERA.items()}
    try:
        env = task.make(render_mode="rgb_array", **kwargs)
    except TypeError:  # suites whose envs take no frame size (their frames are resized)
        env = task.make(render_mode="rgb_array")
    if "rgb_array" not in (env.unwrapped.metadata.get("render_modes") or []):
        env.close()
        raise UserError(f"task {task.name} (suite {task.suite}) does not render frames")
    return env


def close_render_env(env) -> None:
    """Close ``env`` and free its GL contexts now. MuJoCo's OSMesa context frees itself again when garbage
    collected, which at interpreter exit (its module already torn down) prints a traceback; dropping the
    viewers while everything is alive makes that second free a harmless no-op."""
    import gc

    env.close()
    renderer = getattr(env.unwrapped, "mujoco_renderer", None)
    viewers = getattr(renderer, "_viewers", None)
    if isinstance(viewers, dict):
        viewers.clear()
        renderer.viewer = None
    gc.collect()


def _frame(env, width: int, height: int) -> np.ndarray:
    try:
        frame = env.render()
    except Exception as exc:  # noqa: BLE001  (GL failures surface as many types)
        msg = str(exc).strip().splitlines()
        raise NoGLBackend(f"rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')} "
                          f"({type(exc).__name__}: {msg[0][:120] if msg else ''}); {GL_HINT}") from None
    frame = np.asarray(frame)
    if frame.shape[:2] != (height, width):
        from PIL import Image

        frame = np.asarray(Image.fromarray(frame[..., :3]).resize((width, height)))
    return frame


def play(agent, env, episodes: int, *, width: int, height: int, seed_base: int | None = None, label: str = "",
         progress: Callable[[int], Any] | None = None) -> list[EpisodeClip]:
    """``episodes`` episodes as :func:`reskill_bench.runner.evaluate` plays them, each frame annotated and
    ``width x height`` (``env`` from :func:`make_render_env`).

    ``progress(n)`` is called with the steps done after each step (a tqdm bar's ``update``).
    """
    from reskill_bench.runner import EVAL_SEED_BASE

    base = EVAL_SEED_BASE if seed_base is None else seed_base
    horizon = getattr(env.spec, "max_episode_steps", None) or "?"
    clips = []
    for i in range(episodes):
        clip = EpisodeClip(seed=base + i)
        obs, info = env.reset(seed=clip.seed)
        if hasattr(agent, "reset_episode"):
            agent.reset_episode()
        head = f"{label}ep {i + 1}/{episodes} "
        clip.frames.append(annotate(_frame(env, width, height), f"{head} step 0/{horizon}",
                                    bool(info.get("is_success", False))))
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, deterministic=True))
            clip.ret += float(reward)
            clip.successes.append(bool(info.get("is_success", False)))
            done = terminated or truncated
            clip.frames.append(annotate(_frame(env, width, height), f"{head} step {len(clip.successes)}/{horizon}",
                                        clip.successes[-1]))
            if progress is not None:
                progress(1)
        clips.append(clip)
    return clips


# ------------------------------------------------------------------------------------------------------
# Files
# ------------------------------------------------------------------------------------------------------
def check_video_path(path: str | os.PathLike) -> Path:
    """``path`` as a video file name this module writes (``.gif`` or ``.mp4``), its directory writable."""
    p = Path(path).expanduser()
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise UserError(f"--out {str(path)!r}: the file name must end in {' or '.join(VIDEO_SUFFIXES)}")
    if p.is_dir():
        raise UserError(f"--out {str(path)!r} is a directory; give a file name ending in .gif or .mp4")
    parent = p.parent if str(p.parent) else Path(".")
    existing = next((d for d in (parent, *parent.parents) if d.exists()), Path("."))
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        raise UserError(f"--out {str(path)!r}: {existing} is not a writable directory")
    return p


def write_video(path: str | os.PathLike, clips: Sequence[EpisodeClip], fps: float, hold_s: float = HOLD_S) -> int:
    """Write the clips' frames to ``path`` (``.gif`` or ``.mp4``) at ``fps``; returns the frames written.

    Each episode's last frame is shown ``hold_s`` longer: in a GIF as that frame's duration, in an MP4
    (constant frame rate) as repeats of it. The file is written beside ``path`` and renamed into place.
    """
    path = check_video_path(path)
    frames, durations = [], []
    step_ms = 1000.0 / fps
    for clip in clips:
        frames.extend(clip.frames)
        durations.extend([step_ms] * len(clip.frames))
        durations[-1] += 1000.0 * hold_s
    if not frames:
        raise UserError("nothing to write: no frames")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        gif = path.suffix.lower() == ".gif"
        n = _write_gif(tmp, frames, durations) if gif else _write_mp4(tmp, frames, durations, fps)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return n


def _write_gif(path: Path, frames: list[np.ndarray], durations_ms: list[float]) -> int:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    # GIF delays are in 10 ms units; pillow merges identical neighbours, which the drawn step counter prevents.
    images[0].save(path, save_all=True, append_images=images[1:], duration=[int(round(d)) for d in durations_ms],
                   loop=0, optimize=False)
    return len(images)


def _write_mp4(path: Path, frames: list[np.ndarray], durations_ms: list[float], fps: float) -> int:
    h, w = frames[0].shape[:2]
    if h % 2 or w % 2:
        raise UserError(f"an MP4's frame size must be even, got {w}x{h}")
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary MP4s need)
    except ImportError:
        raise UserError("writing an MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                        "or write a .gif") from None
    n = 0
    with imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p",
                            macro_block_size=2, ffmpeg_log_level="error") as writer:
        for frame, ms in zip(frames, durations_ms):
            for _ in range(max(1, int(round(ms * fps / 1000.0)))):
                writer.append_data(frame)
                n += 1
    return n
