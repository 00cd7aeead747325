"""Child processes of ``bringup.run_all``: start, watch and stop them, one log file each.

Every child runs in its own session with its output in ``<log_dir>/<name>.log`` and gets
SIGTERM when the parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``).  :func:`stop_children`
sends SIGTERM, then SIGKILL after a grace period; :func:`watch` follows a run until its main
child (the world) ends or another child dies, and says why it ended.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import subprocess
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)


@dataclass
class Child:
    """A started child process and its log file."""

    name: str
    proc: subprocess.Popen[bytes]
    log_path: Path
    log: IO[bytes]
    #: The graph nodes inside a container child (:mod:`bringup.container`); empty otherwise.
    members: tuple[str, ...] = ()

    def tail(self, n: int = 15) -> str:
        """The last ``n`` lines of the log, indented (``(empty)`` for an empty log)."""
        if not self.log.closed:
            self.log.flush()
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            lines = []
        return "\n".join("    " + line for line in lines[-n:]) if lines else "    (empty)"

    def describe_exit(self) -> str:
        """``is running``, ``exited with code N`` or ``was killed by SIGNAME``."""
        rc = self.proc.returncode
        if rc is None:
            return "is running"
        if rc < 0:
            try:
                return f"was killed by {signal.Signals(-rc).name}"
            except ValueError:
                return f"was killed by signal {-rc}"
        return f"exited with code {rc}"

    def failure(self) -> str:
        """``node 'NAME' exited with code N; last lines of LOG:`` and the tail of the log; for a
        container, the node inside that failed (:func:`member_failure`) or the nodes it held."""
        who = f"node '{self.name}' {self.describe_exit()}"
        if self.members:
            inside = member_failure(self)
            who = inside or f"node '{self.name}' ({', '.join(self.members)} in one process) {self.describe_exit()}"
        return f"{who}; last lines of {self.log_path}:\n{self.tail()}"


#: A container's line naming the node that ended it (``uav_msgs_py.node_runner.MEMBER_FAILED``,
#: then ``: <exception>`` when a callback of the node raised).
_MEMBER_FAILED_RE = re.compile(r"in-process node '([^']+)' exited with code (-?\d+)(?:: (.*))?")


def member_failure(child: Child) -> str | None:
    """``node 'tracker' exited with code 5 (in process 'container')`` from a container's log
    (``...: RuntimeError: ...`` after it when the node's callback raised), or None when its log
    names no failed node."""
    try:
        text = child.log_path.read_text(errors="replace")
    except OSError:
        return None
    found = _MEMBER_FAILED_RE.findall(text)
    if not found:
        return None
    name, code, raised = found[-1]
    return f"node '{name}' exited with code {code} (in process '{child.name}')" + (f": {raised}" if raised else "")


def child_env(domain_id: int) -> dict[str, str]:
    """This process's environment for a child: its DDS domain, localhost discovery, and
    ``PYTHONPATH`` led by the directory that holds the ``bringup`` package (so that
    ``python -m bringup.recorder`` imports even without an install).

    Args:
        domain_id: the ``ROS_DOMAIN_ID`` of the run.

    Returns:
        The environment mapping.
    """
    env = dict(os.environ)
    env.update({
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "RMW_IMPLEMENTATION": env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        "PYTHONUNBUFFERED": "1",
        "RCUTILS_COLORIZED_OUTPUT": "0",
    })
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def start_child(name: str, argv: list[str], env: dict[str, str], log_dir: Path) -> Child:
    """Start ``argv`` in its own session, output to ``log_dir/<name>.log``, dying with us."""
    path = log_dir / f"{name}.log"
    log = open(path, "wb")  # noqa: SIM115 - closed by stop_children
    proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=_die_with_parent)
    return Child(name, proc, path, log)


def stop_children(children: Sequence[Child], grace_s: float) -> None:
    """SIGTERM every running child, SIGKILL whatever is left after ``grace_s``; never blocks longer."""
    for c in children:
        if c.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                c.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            c.proc.kill()
    for c in children:
        with contextlib.suppress(subprocess.TimeoutExpired):
            c.proc.wait(timeout=2.0)
        c.log.close()


class ChildFailedError(RuntimeError):
    """A child ended before it printed its ready line."""


class Supervisor:
    """The children of one run: started in order, stopped together (``with`` block).

    On exit every child gets SIGTERM and, after ``grace_s``, SIGKILL; the children started with
    ``stop_last=True`` (the recorder, which closes its bag) are stopped after the others, with
    ``last_grace_s``.
    """

    def __init__(self, env: dict[str, str], log_dir: Path, *, grace_s: float, last_grace_s: float) -> None:
        self.env, self.log_dir = env, log_dir
        self.grace_s, self.last_grace_s = grace_s, last_grace_s
        self.children: list[Child] = []
        self.last: list[Child] = []

    def start(self, name: str, argv: list[str], *, ready: tuple[str, float] | None = None,
              stop_last: bool = False, members: tuple[str, ...] = ()) -> Child:
        """Start a child; with ``ready=(line, timeout_s)`` wait until its log shows ``line``;
        ``members``: the graph nodes inside a container child.

        Raises:
            ChildFailedError: when the child exits or stays silent before its ready line.
        """
        child = start_child(name, argv, self.env, self.log_dir)
        child.members = members
        (self.last if stop_last else self.children).append(child)
        if ready is not None and not wait_for_line(child, *ready):
            raise ChildFailedError(f"node '{name}' {child.describe_exit()} before it was ready:\n{child.tail()}")
        return child

    @property
    def all(self) -> list[Child]:
        """Every child, the ``stop_last`` ones last."""
        return self.children + self.last

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        stop_children(self.children, self.grace_s)
        stop_children(self.last, self.last_grace_s)


class SignalInterruptError(Exception):
    """SIGINT or SIGTERM arrived while :func:`signals_interrupt` was active.

    Attributes:
        signum: the signal's number (the exit code convention is ``128 + signum``).
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class SignalGuard:
    """What :func:`signals_interrupt` yields: the first signal and whether one may still raise.

    Only the first SIGINT or SIGTERM raises :class:`SignalInterruptError`, and only before
    :meth:`shield`; any later one is noted on stderr once and otherwise ignored, so that a
    second Ctrl-C during the clean-up (children stopping, the bag closing) never aborts it.

    Attributes:
        received: the number of the first signal received, or None.
    """

    def __init__(self, label: str = "run_all") -> None:
        self.received: int | None = None
        self.label = label
        self._raising = True
        self._noted = False

    def shield(self) -> None:
        """From now on a signal is recorded, never raised (the clean-up has begun)."""
        self._raising = False

    def handler(self, signum: int, frame: FrameType | None) -> None:
        """The signal handler (installed by :func:`signals_interrupt`)."""
        if self.received is None:
            self.received = signum
            if self._raising:
                self._raising = False
                raise SignalInterruptError(signum)
            return
        if not self._noted:
            self._noted = True
            with contextlib.suppress(OSError):
                os.write(2, f"{self.label}: {signal.Signals(signum).name} again: still stopping every "
                            f"node and closing the bag; please wait\n".encode())


@contextlib.contextmanager
def signals_interrupt(label: str = "run_all") -> Iterator[SignalGuard]:
    """Within the block the first SIGINT or SIGTERM raises :class:`SignalInterruptError` (see
    :class:`SignalGuard`); the old handlers after."""
    guard = SignalGuard(label)
    previous = {sig: signal.signal(sig, guard.handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield guard
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def wait_for_line(child: Child, line: str, timeout_s: float) -> bool:
    """Whether ``line`` appears in the child's log within ``timeout_s`` (False if it exits)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if line in child.log_path.read_text(errors="replace"):
                return True
        except OSError:
            pass
        if child.proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def describe_end(end: Child | str, main: Child) -> str:
    """What :func:`watch` returned, as a message: the main child's own words
    (:func:`main_failure`) and log path, another dead child's exit and log tail, or the message."""
    if isinstance(end, str):
        return end
    if end is main:
        return f"{main_failure(main)}\n  ({main.name} log {main.log_path})"
    return end.failure()


def main_failure(main: Child) -> str:
    """The main child's own words about why it ended (the world's stall error names the topic)."""
    text = main.log_path.read_text(errors="replace") if main.log_path.exists() else ""
    for line in reversed(text.splitlines()):
        if ((line.startswith("world: ") and not line.startswith("world: drops: "))  # not a container's drop line
                or "stall at frame" in line or "graph not matched" in line):
            return line.removeprefix("world: ")
    return member_failure(main) or f"the {main.name} {main.describe_exit()}"


def watch(main: Child, children: Sequence[Child], frames: Callable[[], int], n_frames: int, *,
          on_frames: Callable[[int], None], drain_s: float, idle_timeout_s: float) -> Child | str | None:
    """Follow a run until ``main`` ends or another child dies.

    Args:
        main: the child whose clean exit ends the run (the world).
        children: every child to watch (``main`` among them).
        frames: how many frames the consumer (the evaluation) has received so far.
        n_frames: the frames of a complete run.
        on_frames: called with the count of new frames whenever it grows.
        drain_s: after ``main`` exits cleanly, how long to wait for the consumer's next frame
            (the wait goes on while frames keep arriving).
        idle_timeout_s: a run with no new frame for this long (wall seconds) fails.

    Returns:
        None for a complete run; the child that died first (``main`` for a failed main);
        or a message when frames are missing or nothing moved for ``idle_timeout_s``.
    """
    idle_since = time.monotonic()
    last = 0

    def progress() -> None:
        nonlocal last, idle_since
        now = frames()
        if now != last:
            on_frames(now - last)
            last, idle_since = now, time.monotonic()

    while True:
        progress()
        dead = [c for c in children if c.proc.poll() is not None]
        if main in dead and main.proc.returncode == 0:
            # the consumer may lag the world (it is outside the lockstep loop): wait while it
            # still makes progress, and give up after drain_s without a new frame
            deadline = time.monotonic() + drain_s
            while frames() < n_frames and time.monotonic() < deadline:
                before = last
                progress()
                if last != before:
                    deadline = time.monotonic() + drain_s
                time.sleep(0.01)
            progress()
            others = [c for c in dead if c is not main]
            if others:
                return others[0]
            if last < n_frames:
                return f"the {main.name} finished but the evaluation received only {last} of {n_frames} frames"
            return None
        if main in dead:
            return main
        if dead:
            return dead[0]
        if time.monotonic() - idle_since > idle_timeout_s:
            return f"no frame for {idle_timeout_s:.0f} s and no node reported why"
        time.sleep(0.02)
