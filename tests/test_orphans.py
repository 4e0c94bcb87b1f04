"""Nothing outlives a killed command: collection workers end with a `kill -9`'d collector, and a sweep
driver's local Ray (its agents included) ends with a `kill -9`'d driver through the reaper."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from reskill_bench.sweep import reaper


def alive(pid: int) -> bool:
    """Running (a zombie is dead: it only waits to be reaped)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    deadline = time.time() + timeout_s
    while time.time() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if alive(p)]


def start_script(path: Path, code: str, env: dict | None = None) -> tuple[subprocess.Popen, dict]:
    """Run ``code`` as a script; returns it and the JSON line it prints once set up."""
    path.write_text(textwrap.dedent(code))
    proc = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})
    line = proc.stdout.readline()
    assert line, f"{path.name} exited with {proc.wait()}"
    return proc, json.loads(line)


def kill_unreaped(proc: subprocess.Popen) -> None:
    """``kill -9`` and leave it a zombie for now, as a shell that has not waited yet would."""
    os.kill(proc.pid, signal.SIGKILL)
    deadline = time.time() + 10
    while alive(proc.pid) and time.time() < deadline:
        time.sleep(0.05)


pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


def test_collection_workers_end_with_a_killed_collector(tmp_path):
    """The collector's pool: a fork server's children, set up by the collector's own initializer."""
    proc, info = start_script(tmp_path / "collector.py", """
        import json, multiprocessing as mp, os, time
        from concurrent.futures import ProcessPoolExecutor
        from reskill_bench.data.rollout import worker_init

        if __name__ == "__main__":
            pool = ProcessPoolExecutor(2, mp_context=mp.get_context("forkserver"), initializer=worker_init,
                                       initargs=(os.getpid(),))
            pids = sorted({f.result() for f in [pool.submit(os.getpid) for _ in range(4)]})
            print(json.dumps({"workers": pids}), flush=True)
            time.sleep(120)
    """)
    try:
        workers = info["workers"]
        assert workers and all(alive(p) for p in workers)
        kill_unreaped(proc)
        assert wait_gone(workers, 3.0) == [], "collection workers outlived the collector"
    finally:
        proc.kill()
        proc.wait()


FAKE_RAYLET = textwrap.dedent("""
    import os, subprocess, sys, time
    # an agent renames itself (no session dir on its command line); the raylet's pid is in its environment
    agent = subprocess.Popen(["ray::FakeAgent", "-c", "import time; time.sleep(120)"], executable=sys.executable,
                             env={**os.environ, "RAY_RAYLET_PID": str(os.getpid())})
    print(agent.pid, flush=True)
    time.sleep(120)
""")
SLEEP = "import time; time.sleep(120)"
HOLD_LOG = "import sys, time; f = open(sys.argv[1], 'w'); print(1, flush=True); time.sleep(120)"


def test_reaper_ends_the_session_and_only_it(tmp_path):
    session = tmp_path / "session_2026-01-01_00-00-00_000000_1"
    (session / "logs").mkdir(parents=True)
    fake_raylet = tmp_path / "raylet"
    fake_raylet.symlink_to(sys.executable)
    proc, info = start_script(tmp_path / "driver.py", f"""
        import importlib.util, json, os, subprocess, sys, time
        spec = importlib.util.spec_from_file_location("reaper", {reaper.__file__!r})  # not the whole harness
        reaper = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(reaper)

        def start(argv0, *args, env=None, log=False):
            p = subprocess.Popen([argv0, *args], executable=sys.executable, env={{**os.environ, **(env or {{}})}},
                                 stdout=subprocess.PIPE if log else None, text=True)
            if log:
                p.stdout.readline()  # its file is open
            return p

        raylet = subprocess.Popen([{str(fake_raylet)!r}, "-c", {FAKE_RAYLET!r}, "--session-dir={session}"],
                                  stdout=subprocess.PIPE, text=True)
        agent = int(raylet.stdout.readline())
        gcs = start("python", "-c", {SLEEP!r}, "--log_dir={session}/logs")
        node_agent = start("ray::DashboardAgent", "-c", {SLEEP!r}, env={{"RAY_NODE_ID": "n1"}})
        worker = start("ray::IDLE", "-c", {HOLD_LOG!r}, "{session}/logs/worker.out", log=True)
        # bystanders: the session named in a plain argument or holding its log open but not Ray's, Ray
        # processes of another node, a plain process that happens to carry the node's id
        reader = start("tail", "-c", {HOLD_LOG!r}, "{session}/logs/x.out", log=True)
        other = start("ray::IDLE", "-c", {HOLD_LOG!r}, "{tmp_path}/other.out", env={{"RAY_NODE_ID": "n2"}}, log=True)
        plain = start("python", "-c", {SLEEP!r}, env={{"RAY_NODE_ID": "n1"}})
        reaper.start({str(session)!r}, "n1")
        print(json.dumps({{"session": [raylet.pid, agent, gcs.pid, node_agent.pid, worker.pid],
                           "bystanders": [reader.pid, other.pid, plain.pid]}}), flush=True)
        time.sleep(120)
    """)
    try:
        assert all(alive(p) for p in info["session"] + info["bystanders"])
        kill_unreaped(proc)
        assert wait_gone(info["session"], 5.0) == [], "session processes outlived the driver"
        assert all(alive(p) for p in info["bystanders"])
    finally:
        _kill_all(info["session"] + info["bystanders"], proc)


def test_reaper_where_nothing_is_left():
    proc = reaper.start("/nonexistent/session_x")
    assert proc is not None
    reaper.stop(proc)
    assert proc.returncode == 0
    assert reaper.start("") is None


def test_local_ray_ends_with_a_killed_sweep_driver(tmp_path):
    """The real thing: Ray's GCS and raylet die with the driver by themselves; its DashboardAgent and
    RuntimeEnvAgent would linger about a minute (their report to the dead GCS waits out a 60 s timeout)."""
    pytest.importorskip("ray")
    proc, info = start_script(tmp_path / "sweep_driver.py", """
        import json, os, time
        from reskill_bench.sweep import driver, reaper

        ray, started = driver._start_ray(None, 1)
        proc = driver._start_reaper(ray)
        context = ray.get_runtime_context()
        session = os.path.join(context.get_temp_dir(), context.get_session_name())
        deadline = time.time() + 60
        while time.time() < deadline:  # the raylet starts its agents a moment after ray.init returns
            pids = reaper.session_processes(session, reaper.markers(session, context.get_node_id()))
            names = {p: open(f"/proc/{p}/cmdline", "rb").read().split(b"\\0")[0].decode() for p in pids}
            if {"ray::DashboardAgent", "ray::RuntimeEnvAgent"} <= set(names.values()):
                break
            time.sleep(0.2)
        print(json.dumps({"reaper": proc is not None, "pids": pids, "names": names}), flush=True)
        time.sleep(120)
    """, env={"RAY_USAGE_STATS_ENABLED": "0", "OMP_NUM_THREADS": "1"})
    pids = info["pids"]
    try:
        assert info["reaper"]
        names = " ".join(info["names"].values())
        assert "ray::DashboardAgent" in names and "ray::RuntimeEnvAgent" in names, names
        kill_unreaped(proc)
        assert wait_gone(pids, 10.0) == [], {p: info["names"][str(p)] for p in pids if alive(p)}
    finally:
        _kill_all(pids, proc)


def _kill_all(pids, proc) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.kill()
    proc.wait()
