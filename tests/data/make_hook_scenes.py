"""Record Complex Hook's per-seed scenes into ``hook_scenes.json`` (the fixture of tests/test_hook_scene.py).

The fixture was written by running this script on the implementation that recompiled the model at every
reset (commit 931cfcf), so the test pins the scenes and physics of that implementation: for each seed the
sampled object (shape, size, mass, friction) and bumps as the compiled model holds them, the observation
after ``reset(seed)`` and after 20 seeded random actions, and the noise-free hook demonstrator's episodes.
Floats are written with ``repr`` precision (JSON round-trips them exactly).

    python tests/data/make_hook_scenes.py   # rewrites tests/data/hook_scenes.json from the current code
"""

from __future__ import annotations

import json
import os

import mujoco
import numpy as np

from reskill_bench.data.collect import episode_rng, run_episode
from reskill_bench.tasks import get_task
from reskill_bench.tasks.demonstrators import get_demonstrator

SCENE_SEEDS = range(15)  # every (shape, bump count) pair occurs: box 11, 14; cylinder 12
RANDOM_STEPS = 20
DEMO_EPISODES = 20
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "hook_scenes.json")


def scene_record(env) -> dict:
    """The current episode's object and bumps as the compiled model holds them, and as sampled."""
    u = env.unwrapped
    m = u.model
    v = u.variant()
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object0")
    body = m.geom_bodyid[geom]
    bumps = [g for g in range(m.ngeom) if m.geom(g).name.startswith("bump")]
    return {
        "shape": v["shape"], "size": v["size"].tolist(), "mass": v["mass"], "friction": v["friction"],
        "bump_centres": v["bump_centres"].tolist(), "bump_halves": v["bump_halves"].tolist(),
        "model": {
            "geom_type": int(m.geom_type[geom]), "geom_size": m.geom_size[geom].tolist(),
            "geom_friction": m.geom_friction[geom].tolist(), "body_mass": float(m.body_mass[body]),
            "body_inertia": m.body_inertia[body].tolist(), "body_ipos": m.body_ipos[body].tolist(),
            "body_iquat": m.body_iquat[body].tolist(),
            "bump_pos": m.geom_pos[bumps].tolist(), "bump_size": m.geom_size[bumps].tolist(),
        },
    }


def obs_record(obs: dict) -> dict:
    return {k: obs[k].tolist() for k in ("observation", "achieved_goal", "desired_goal")}


def dumps(data: dict) -> str:
    """JSON with one line per scene and per episode (small, and readable in a diff)."""
    head = {k: v for k, v in data.items() if not isinstance(v, list)}
    parts = [json.dumps(head)[:-1]]
    for key in (k for k, v in data.items() if isinstance(v, list)):
        rows = ",\n  ".join(json.dumps(r) for r in data[key])
        parts.append(f'"{key}": [\n  {rows}\n ]')
    return ",\n ".join(parts) + "\n}\n"


def main() -> None:
    env = get_task("fetch-complex-hook").make()
    scenes = []
    for seed in SCENE_SEEDS:
        obs, _ = env.reset(seed=seed)
        rec = {"seed": seed, **scene_record(env), "reset_obs": obs_record(obs)}
        for a in np.random.default_rng(seed).uniform(-1.0, 1.0, size=(RANDOM_STEPS, 4)):
            obs, *_ = env.step(a)
        rec["stepped_obs"] = obs_record(obs)
        scenes.append(rec)
    demos = []
    for i in range(DEMO_EPISODES):
        env_seed, rng = episode_rng(0, i)
        ep = run_episode(env, get_demonstrator("hook", noise=0.0), env_seed, rng)
        demos.append({"index": i, "env_seed": env_seed, "steps": len(ep), "success": bool(ep.success[-1]),
                      "ever_success": bool(ep.success.any()), "final_achieved": ep.achieved_goal[-1].tolist()})
    env.close()
    data = {"task": "fetch-complex-hook", "random_steps": RANDOM_STEPS, "scenes": scenes, "demonstrator": demos}
    with open(OUT, "w") as f:
        f.write(dumps(data))
    print(f"wrote {OUT}: {len(scenes)} scenes, {len(demos)} demonstrator episodes "
          f"({sum(d['success'] for d in demos)} successful)")


if __name__ == "__main__":
    main()
