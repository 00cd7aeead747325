"""The node graph in lockstep, every node its own process: speed against the DDS hop floor, memory.

Figures (each measured in this run, side by side: these machines are shared and noisy):

* ``graph_fps[planner]``: frames per second of ``python -m bringup.run_all`` on ``paper`` (100 s,
  1,000 frames, lockstep), timed by run_all's evaluation from the first frame to the last;
  ``realtime_factor`` = fps x Ts.  Target: at least 50x real time at 10 Hz (500 frames/s).
* ``hop_floor_loops_per_s``: a ring of as many processes as the graph's lockstep loop
  (world -> sensor -> tracker -> manager -> planner -> world: 5), each a minimal relay node
  (:mod:`bench.relay_node`) with the graph's executor and QoS: the loop rate with no work at
  all.  Measured before and after the graph runs; the mean is the floor.
* ``graph_over_floor``: graph fps / floor, the fraction of the transport's best the graph gets
  (the rest is the nodes' work: message conversion, the cores, rclpy (de)serialisation).
* ``rss_mb``: the peak RSS of each node process during the baseline run (psutil, sampled every
  0.1 s); target < 150 MB each.
* ``processes``: the same lockstep run (method2, else baseline) in each ``--processes`` layout
  (per-node, per-uav, one), :data:`LAYOUT_REPEATS` rounds interleaved; ``one_over_per_node``
  is the mean fps of ``one`` over that of ``per-node`` (issue 11's goal on ``team2``: >= 2),
  ``rss_mb`` each layout's peak per process (a container is named by its nodes, ``a+b+...``),
  ``node_cpu_ms_per_frame`` the CPU the node processes spent per frame in each run (start-up
  included) and ``stepping_cpu_ms_per_frame`` the same from the first frame on (start-up
  excluded): steadier than frames/s on a shared machine, and on 2 CPUs ``one`` can reach 2x
  the frames/s of ``per-node`` only where ``per-node`` spends 4x its CPU per frame.
* ``team_processes``: the same on ``team2`` with ``team-holdall`` (:data:`TEAM_DURATION_S`): two
  UAVs' nodes in their namespaces and the comms node (a namespaced node is named
  ``<uav>/<module>``).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil

ROOT = Path(__file__).resolve().parent.parent
RING_SIZE = 5
RING_LOOPS = 3000
DURATION_S = 100.0
TARGET_FPS = 500.0
TARGET_RSS_MB = 150.0
#: The process layouts of ``run_all --processes`` and how many interleaved rounds of each.
LAYOUTS = ("per-node", "per-uav", "one")
LAYOUT_REPEATS = 2
#: The team's layout runs: ``team2``, ``team-holdall``, this long (the team's frames are slower).
TEAM_DURATION_S = 60.0


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env.update({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _domain() -> int:
    return random.SystemRandom().randint(1, 232)


def hop_floor(size: int = RING_SIZE, loops: int = RING_LOOPS) -> float:
    """Loops per second of a ring of ``size`` relay processes (0.0 if it did not complete)."""
    env = _env(_domain())
    cmd = [sys.executable, "-m", "bench.relay_node", "--size", str(size), "--loops", str(loops)]
    relays = [subprocess.Popen(cmd + ["--index", str(i)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL) for i in range(1, size)]
    try:
        out = subprocess.run(cmd + ["--index", "0"], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=120).stdout
        return float(json.loads(out.strip().splitlines()[-1])["loops_per_s"])
    except (subprocess.TimeoutExpired, ValueError, IndexError, KeyError):
        return 0.0
    finally:
        for p in relays:
            p.terminate()
        for p in relays:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()


def _process_name(cmdline: list[str]) -> str | None:
    """A node process's name (its module's last part), a container's by its nodes (``a+b``)."""
    if "bringup.container" in cmdline:
        return "+".join(cmdline[i + 1] for i, a in enumerate(cmdline[:-1]) if a == "--node")
    name = next((a.rsplit(".", 1)[-1] for a in cmdline if a.endswith("_node")), None)
    ns = next((a.split(":=", 1)[1].strip("/") for a in cmdline if a.startswith("__ns:=")), "")
    return f"{ns}/{name}" if ns and name else name


#: What run_all prints on stderr when the graph starts stepping (start-up is over).
STEPPING = "graph matched, stepping"


def graph_run(planner: str, duration_s: float = DURATION_S, processes: str = "per-node",
              scenario: str = "paper") -> dict[str, Any]:
    """One lockstep run_all (``--processes``): its summary fps, the peak RSS of each process and
    the CPU time of the node processes per frame: ``node_cpu_ms_per_frame`` over the whole run
    (start-up included, run_all's own excluded) and ``stepping_cpu_ms_per_frame`` from the
    moment run_all says the graph steps (:data:`STEPPING`) to the end (start-up excluded)."""
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        summary = Path(tmp) / "summary.json"
        cmd = [sys.executable, "-m", "bringup.run_all", "--scenario", scenario, "--seed", "1", "--planner", planner,
               "--duration", str(duration_s), "--summary-json", str(summary), "--domain-id", str(_domain()),
               "--processes", processes]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=_env(0), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        err_chunks: list[bytes] = []
        stepping = threading.Event()

        def read_stderr() -> None:  # tqdm's progress has no newlines: read chunks
            assert proc.stderr is not None
            while chunk := os.read(proc.stderr.fileno(), 4096):
                err_chunks.append(chunk)
                if not stepping.is_set() and STEPPING.encode() in b"".join(err_chunks[-2:]):
                    stepping.set()

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        rss: dict[str, float] = {}
        cpu: dict[int, float] = {}  # CPU seconds of each node process, as last sampled
        cpu_at_stepping: float | None = None
        t0 = time.monotonic()
        try:
            parent = psutil.Process(proc.pid)
            while proc.poll() is None and time.monotonic() - t0 < 600:
                try:
                    rss["run_all"] = max(rss.get("run_all", 0.0), parent.memory_info().rss / 1e6)
                    for c in parent.children():
                        name = _process_name(c.cmdline())
                        if name:
                            rss[name] = max(rss.get(name, 0.0), c.memory_info().rss / 1e6)
                            t = c.cpu_times()
                            cpu[c.pid] = t.user + t.system
                except psutil.Error:
                    pass
                if cpu_at_stepping is None and stepping.is_set():
                    cpu_at_stepping = sum(cpu.values())
                time.sleep(0.1)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            reader.join(timeout=10)
        err = b"".join(err_chunks).decode(errors="replace")
        if proc.returncode != 0 or not summary.exists():
            return {"ok": False, "error": err.strip().splitlines()[-3:] if err else f"exit {proc.returncode}"}
        s = json.loads(summary.read_text())
        frames = max(int(s["frames"]), 1)
        out = {"ok": True, "fps": float(s["frames_per_second"]), "frames": s["frames"],
               "node_cpu_ms_per_frame": round(1e3 * sum(cpu.values()) / frames, 2),
               "rss_mb": {k: round(v, 1) for k, v in sorted(rss.items())}}
        if cpu_at_stepping is not None:
            out["stepping_cpu_ms_per_frame"] = round(1e3 * (sum(cpu.values()) - cpu_at_stepping) / frames, 2)
        return out


def layouts(planner: str, repeats: int = LAYOUT_REPEATS, scenario: str = "paper",
            duration_s: float = DURATION_S) -> dict[str, Any]:
    """Each ``--processes`` layout, ``repeats`` interleaved rounds: fps per run, the mean,
    the ratio ``one`` / ``per-node`` and each layout's peak RSS per process."""
    got: dict[str, list[dict[str, Any]]] = {layout: [] for layout in LAYOUTS}
    for _ in range(repeats):
        for layout in LAYOUTS:
            got[layout].append(graph_run(planner, duration_s, processes=layout, scenario=scenario))
    out: dict[str, Any] = {"planner": planner, "scenario": scenario}
    means: dict[str, float] = {}
    for layout, runs in got.items():
        ok = [r for r in runs if r["ok"]]
        if len(ok) < len(runs):
            out[f"failed_{layout}"] = [r for r in runs if not r["ok"]]
        if ok:
            means[layout] = sum(r["fps"] for r in ok) / len(ok)
            out[layout] = {"fps": [round(r["fps"], 1) for r in ok], "mean_fps": round(means[layout], 1),
                           "node_cpu_ms_per_frame": [r["node_cpu_ms_per_frame"] for r in ok],
                           "stepping_cpu_ms_per_frame": [r.get("stepping_cpu_ms_per_frame") for r in ok],
                           "rss_mb": {k: max(r["rss_mb"].get(k, 0.0) for r in ok)
                                      for k in sorted({k for r in ok for k in r["rss_mb"]})}}
    if "one" in means and "per-node" in means:
        out["one_over_per_node"] = round(means["one"] / means["per-node"], 3)
    if "per-uav" in means and "per-node" in means:
        out["per_uav_over_per_node"] = round(means["per-uav"] / means["per-node"], 3)
    return out


def run() -> dict[str, Any]:
    """The graph benchmark: lockstep frames/s, the DDS hop floor, the process layouts, RSS."""
    from uav_planner.policy import policy_names

    planners = ["baseline"] + (["method2"] if "method2" in policy_names() else [])
    floor_before = hop_floor()
    runs = {p: graph_run(p) for p in planners}
    processes = layouts("method2" if "method2" in planners else "baseline")
    team = layouts("team-holdall", scenario="team2", duration_s=TEAM_DURATION_S) if "team-holdall" in policy_names() else {}
    floor_after = hop_floor()
    floors = [f for f in (floor_before, floor_after) if f > 0]
    floor = sum(floors) / len(floors) if floors else 0.0
    out: dict[str, Any] = {
        "hop_floor_loops_per_s": round(floor, 1),
        "hop_floor_samples": [round(floor_before, 1), round(floor_after, 1)],
        "ring_processes": RING_SIZE,
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    for p, r in runs.items():
        if not r["ok"]:
            out[f"graph_{p}"] = r
            continue
        out[f"graph_fps_{p}"] = round(r["fps"], 1)
        out[f"realtime_factor_{p}"] = round(r["fps"] * 0.1, 1)
        out[f"graph_over_floor_{p}"] = round(r["fps"] / floor, 3) if floor else None
    base = runs.get("baseline", {})
    if base.get("ok"):
        out["rss_mb"] = base["rss_mb"]
        node_rss = [v for k, v in base["rss_mb"].items() if k != "run_all"]
        out["max_node_rss_mb"] = max(node_rss) if node_rss else None
        out["rss_target_met"] = bool(node_rss) and max(node_rss) < TARGET_RSS_MB
        out["fps_target_met"] = base["fps"] >= TARGET_FPS
    out["processes"] = processes
    out["team_processes"] = team
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
