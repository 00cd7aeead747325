"""Hostile input against a lockstep run: does any message from a foreign publisher change the run?

``python -m bench --only faults`` (or ``python -m bench.bench_faults``) runs ``bringup.run_all``
twice on ``paper`` (seed 1, baseline, 60 s, lockstep), each in a domain of its own
(:mod:`bringup.domains`):

* clean: nothing else on the domain;
* faulty: a separate rclpy node (``fault_injector``) on the same domain copies the last real
  message of every input topic of the graph (every topic of :data:`uav_msgs_py.graph.TOPICS`
  with a subscriber among the graph's nodes) and publishes, at :data:`RATE_HZ` per topic, one of
  :data:`KINDS` in turn:

  - ``nan``: every float of the message NaN (a cloud's float fields too);
  - ``absurd``: every float 1e300 (3e38 in a float32 field);
  - ``duplicate``: the copy unchanged (same stamp, second publisher);
  - ``future``: the copy stamped 1e6 s ahead;
  - ``foreign``: the copy with every float moved by +10 (plausible, wrong, at the frame's stamp).

It prints the messages injected (per kind), the drops per reason the faulty run's summary reports
(``drops`` of ``--summary-json``: every node's ``drops:`` line), and whether the faulty run's
summary equals the clean one (frames and every error figure; the timing left out), with the
faulty run's exit code, whether it reported a stall, and its last lines when it failed.  Goal:
identical, no crash, no false stall.
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DURATION_S = 60.0
RATE_HZ = 50.0
KINDS = ("nan", "absurd", "duplicate", "future", "foreign")
#: The graph nodes whose inputs are attacked (the recorder and the evaluation are run_all's).
GRAPH_ROLES = ("world", "sensor", "tracker", "gimbal_manager", "path_planner")
FUTURE_S = 1e6
RUN_TIMEOUT_S = 900.0


def _env(domain: int) -> dict[str, str]:
    """bench_graph's child environment, with ``src/bringup`` on the path (no install needed)."""
    from bench.bench_graph import _env as graph_env

    env = graph_env(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src" / "bringup"), env["PYTHONPATH"]])
    return env


def input_topics(uav: str = "uav0") -> list[tuple[str, str]]:
    """``(absolute topic, msgtype)`` of every topic a graph node subscribes to."""
    from uav_msgs_py import graph

    out = []
    for name, row in graph.topic_names([uav]):
        if any(s.role in GRAPH_ROLES for s in row.subscribers) or row.key == "clock":
            out.append((name, row.msgtype))
    return out


# ---- message surgery ------------------------------------------------------------------------

_FLOAT_TYPES = {"double", "float"}


def _map_floats(msg: Any, fn: Any) -> None:
    """Apply ``fn(value, is_float32)`` to every float field of an rclpy message, recursively
    (sequences and arrays too); stamps (integers) are left alone; a PointCloud2's float fields
    are rewritten in its data."""
    if type(msg).__name__ == "PointCloud2":
        _map_cloud_floats(msg, fn)
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        base = kind.split("[")[0].removeprefix("sequence<").rstrip(">").split(",")[0]
        if base in _FLOAT_TYPES:
            f32 = base == "float"
            if isinstance(value, float):
                setattr(msg, name, fn(value, f32))
            else:
                setattr(msg, name, [fn(float(v), f32) for v in value])
        elif hasattr(value, "get_fields_and_field_types"):
            _map_floats(value, fn)
        elif isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            for v in value:
                _map_floats(v, fn)


def _map_cloud_floats(msg: Any, fn: Any) -> None:
    import numpy as np

    n = int(msg.width) * int(msg.height)
    if n == 0 or not msg.fields:
        return
    raw = bytearray(bytes(msg.data))
    step = int(msg.point_step)
    for f in msg.fields:
        dtype = {7: "<f4", 8: "<f8"}.get(int(f.datatype))
        if dtype is None:
            continue
        size = 4 if dtype == "<f4" else 8
        for i in range(n):
            off = i * step + int(f.offset)
            v = float(np.frombuffer(raw, dtype=dtype, count=1, offset=off)[0])
            raw[off:off + size] = np.array([fn(v, size == 4)], dtype=dtype).tobytes()
    msg.data = bytes(raw)


def _shift_stamp(msg: Any, seconds: float) -> None:
    stamp = msg.clock if type(msg).__name__ == "Clock" else getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return
    total = stamp.sec + stamp.nanosec * 1e-9 + seconds
    stamp.sec = int(total)
    stamp.nanosec = int(round((total - int(total)) * 1e9)) % 1_000_000_000


def corrupt(msg: Any, kind: str) -> Any:
    """A copy of ``msg`` damaged as ``kind`` (one of :data:`KINDS`)."""
    out = copy.deepcopy(msg)
    if kind == "nan":
        _map_floats(out, lambda v, f32: math.nan)
    elif kind == "absurd":
        _map_floats(out, lambda v, f32: 3e38 if f32 else 1e300)
    elif kind == "future":
        _shift_stamp(out, FUTURE_S)
    elif kind == "foreign":
        _map_floats(out, lambda v, f32: v + 10.0 if math.isfinite(v) else v)
    return out


# ---- the injector -----------------------------------------------------------------------------


class Injector:
    """A node on the run's domain that echoes every input topic back damaged (see the module
    docstring); :meth:`start` spins it in a thread until :meth:`stop`."""

    def __init__(self, domain: int, uav: str = "uav0") -> None:
        import rclpy
        from rclpy.node import Node

        from bringup.recorder import message_class
        from uav_msgs_py import qos

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = Node("fault_injector", context=self.context)
        self.last: dict[str, bytes] = {}  # the last real message of each topic (CDR)
        self.own: dict[bytes, None] = {}  # what we published (our own echoes are not "real")
        self.types: dict[str, Any] = {}
        self.pubs: dict[str, Any] = {}
        self.injected: Counter[str] = Counter()
        self.per_topic: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        for topic, msgtype in input_topics(uav):
            cls = message_class(msgtype)
            profile = qos.qos_for_topic(topic)
            self.types[topic] = cls
            self.pubs[topic] = self.node.create_publisher(cls, topic, profile)
            self.node.create_subscription(cls, topic, self._keep(topic), profile, raw=True)
        self._k = 0
        self.node.create_timer(1.0 / RATE_HZ, self._tick)
        from uav_msgs_py.node_runner import make_executor

        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _keep(self, topic: str) -> Any:
        def cb(data: bytes) -> None:
            with self._lock:
                if data not in self.own:
                    self.last[topic] = data
        return cb

    def _tick(self) -> None:
        kind = KINDS[self._k % len(KINDS)]
        self._k += 1
        from rclpy.serialization import deserialize_message, serialize_message

        with self._lock:
            seen = dict(self.last)
        for topic, raw in seen.items():
            data = raw if kind == "duplicate" else serialize_message(corrupt(deserialize_message(raw, self.types[topic]), kind))
            with self._lock:
                self.own[data] = None
                while len(self.own) > 10_000:
                    del self.own[next(iter(self.own))]
            self.pubs[topic].publish(data)
            self.injected[kind] += 1
            self.per_topic[topic] += 1

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context went down under us
                return

    def start(self) -> None:
        """Start spinning the injector's executor in its thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the spinning thread, then shut the executor and the node's context down."""
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# ---- the runs ---------------------------------------------------------------------------------


def run_all(domain: int, summary: Path, duration_s: float, inject: bool = False) -> dict[str, Any]:
    """One lockstep run_all in ``domain``; with ``inject`` an :class:`Injector` joins the domain
    once run_all has started its first node (before that, run_all would take the injector's
    publishers for another graph and refuse the domain).

    Returns:
        ``{"rc", "summary" (or None), "stderr", "wall_s", "injector" (or None)}``.
    """
    cmd = [sys.executable, "-m", "bringup.run_all", "--scenario", "paper", "--seed", "1", "--planner",
           "baseline", "--duration", str(duration_s), "--summary-json", str(summary),
           "--domain-id", str(domain)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    lines: list[str] = []
    started = threading.Event()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            if line.startswith("run_all: started "):
                started.set()
        started.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    injector = None
    try:
        if inject:
            started.wait(timeout=RUN_TIMEOUT_S)
            if proc.poll() is None:
                injector = Injector(domain)
                injector.start()
        proc.wait(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    finally:
        if injector is not None:
            injector.stop()
    reader.join(timeout=10.0)
    doc = json.loads(summary.read_text()) if summary.exists() else None
    return {"rc": proc.returncode, "summary": doc, "stderr": "".join(lines),
            "wall_s": round(time.monotonic() - t0, 1), "injector": injector}


def scores(doc: dict[str, Any]) -> dict[str, Any]:
    """A summary without its timing and drop report: what must not change."""
    return {k: v for k, v in doc.items() if k not in ("frames_per_second", "drops")}


def drops_per_reason(doc: dict[str, Any] | None) -> dict[str, int]:
    """Every node's drops summed per reason."""
    out: Counter[str] = Counter()
    for topics in (doc or {}).get("drops", {}).values():
        for reasons in topics.values():
            for reason, n in reasons.items():
                out[reason] += int(n)
    return dict(sorted(out.items()))


def run(duration_s: float = DURATION_S) -> dict[str, Any]:
    """Run ``paper`` clean and under injected faults and compare the two summaries.

    Args:
        duration_s: simulated seconds of each run.

    Returns:
        The injections, the drops per reason and whether the scores are unchanged.
    """
    from bringup import domains

    with tempfile.TemporaryDirectory(prefix="bench_faults_") as tmp:
        clean_lease, faulty_lease = domains.allocate(), domains.allocate()
        try:
            clean = run_all(clean_lease.domain_id, Path(tmp) / "clean.json", duration_s)
            faulty = run_all(faulty_lease.domain_id, Path(tmp) / "faulty.json", duration_s, inject=True)
        finally:
            clean_lease.release()
            faulty_lease.release()
    injector = faulty["injector"]
    injected: Counter[str] = injector.injected if injector is not None else Counter()
    per_topic: Counter[str] = injector.per_topic if injector is not None else Counter()
    ok = clean["rc"] == 0 and faulty["rc"] == 0 and clean["summary"] and faulty["summary"]
    identical = bool(ok) and scores(clean["summary"]) == scores(faulty["summary"])
    out: dict[str, Any] = {
        "duration_s": duration_s, "rate_hz_per_topic": RATE_HZ, "kinds": list(KINDS),
        "input_topics": [t for t, _ in input_topics()],
        "messages_injected": sum(injected.values()),
        "injected_per_kind": dict(injected),
        "injected_per_topic": dict(per_topic),
        "dropped_per_reason": (drops_per_reason(faulty["summary"]) if faulty["summary"]
                               else "n/a: the faulty run failed and wrote no summary (its drops are in faulty_error)"),
        "drops_per_node": (faulty["summary"] or {}).get("drops", {}),
        "clean_rc": clean["rc"], "faulty_rc": faulty["rc"],
        "crashed": faulty["rc"] != 0, "false_stall": "stall at frame" in faulty["stderr"],
        "summary_identical": "yes" if identical else "no",
        "wall_s_clean": clean["wall_s"], "wall_s_faulty": faulty["wall_s"],
    }
    if clean["rc"] != 0:
        out["clean_error"] = clean["stderr"].strip().splitlines()[-6:]
    if faulty["rc"] != 0:
        out["faulty_error"] = faulty["stderr"].strip().splitlines()[-6:]
    elif not identical and clean["summary"]:
        out["clean_overall"] = clean["summary"].get("overall")
        out["faulty_overall"] = faulty["summary"].get("overall")
    print(f"faults: {out['messages_injected']} messages injected ({RATE_HZ:g} Hz per topic on "
          f"{len(out['input_topics'])} topics: {', '.join(KINDS)}); dropped per reason: "
          f"{out['dropped_per_reason'] or 'none reported'}; summary identical to a clean run: "
          f"{out['summary_identical']} (faulty run exit {faulty['rc']}"
          f"{', a stall' if out['false_stall'] else ''})", flush=True)
    return out


if __name__ == "__main__":
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S), indent=2))
