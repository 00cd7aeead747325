"""bringup.supervisor: start, watch and stop trivial child processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from bringup import supervisor

#: A child that prints a line and then waits for a signal.
WAITER = "import signal, sys; print('ready', flush=True); signal.pause()"
#: A child that ignores SIGTERM (only SIGKILL ends it).
STUBBORN = ("import signal; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); "
            "signal.pause()")


def _py(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_a_started_child_is_ready_then_stopped_by_sigterm(tmp_path: Path) -> None:
    with supervisor.Supervisor(dict(os.environ), tmp_path, grace_s=10.0, last_grace_s=10.0) as sup:
        child = sup.start("waiter", _py(WAITER), ready=("ready", 30.0))
        assert child.proc.poll() is None and child.describe_exit() == "is running"
    assert child.proc.returncode == -signal.SIGTERM
    assert child.describe_exit() == "was killed by SIGTERM"
    assert (tmp_path / "waiter.log").read_text().strip() == "ready"


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace(tmp_path: Path) -> None:
    child = supervisor.start_child("stubborn", _py(STUBBORN), dict(os.environ), tmp_path)
    assert supervisor.wait_for_line(child, "ready", 30.0)
    supervisor.stop_children([child], grace_s=0.5)
    assert child.proc.returncode == -signal.SIGKILL


def test_a_child_that_exits_before_its_ready_line_fails_with_its_log(tmp_path: Path) -> None:
    with (supervisor.Supervisor(dict(os.environ), tmp_path, grace_s=1.0, last_grace_s=1.0) as sup,
          pytest.raises(supervisor.ChildFailedError, match=r"node 'early' exited with code 3(.|\n)*boom")):
        sup.start("early", _py("print('boom'); raise SystemExit(3)"), ready=("ready", 30.0))


def test_watch_ends_with_the_main_child_and_reports_missing_frames(tmp_path: Path) -> None:
    env = dict(os.environ)
    main = supervisor.start_child("world", _py("pass"), env, tmp_path)
    other = supervisor.start_child("other", _py(WAITER), env, tmp_path)
    seen: list[int] = []
    try:
        end = supervisor.watch(main, [main, other], lambda: 2, 2, on_frames=seen.append, drain_s=0.0,
                               idle_timeout_s=600.0)
        assert end is None and seen == [2]
        end = supervisor.watch(main, [main, other], lambda: 1, 2, on_frames=seen.append, drain_s=0.0,
                               idle_timeout_s=600.0)
        assert isinstance(end, str) and "received only 1 of 2 frames" in end
    finally:
        supervisor.stop_children([main, other], grace_s=10.0)


def test_watch_names_the_child_that_died(tmp_path: Path) -> None:
    env = dict(os.environ)
    main = supervisor.start_child("world", _py(WAITER), env, tmp_path)
    dead = supervisor.start_child("sensor", _py("print('bad'); raise SystemExit(4)"), env, tmp_path)
    try:
        dead.proc.wait(timeout=60)
        end = supervisor.watch(main, [main, dead], lambda: 0, 5, on_frames=lambda n: None, drain_s=0.0,
                               idle_timeout_s=600.0)
        assert end is dead
        text = supervisor.describe_end(end, main)
        assert "node 'sensor' exited with code 4" in text and "bad" in text
    finally:
        supervisor.stop_children([main, dead], grace_s=10.0)


def test_signals_interrupt_raises_and_restores_the_handlers() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(supervisor.SignalInterruptError, match="SIGTERM"), supervisor.signals_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)  # delivered to this process before kill returns
        pytest.fail("no SignalInterruptError")  # the handler runs before this line
    assert signal.getsignal(signal.SIGTERM) == before


def test_child_env_lets_a_child_import_bringup_without_an_install(tmp_path: Path) -> None:
    env = supervisor.child_env(7)
    env["PYTHONPATH"] = env["PYTHONPATH"].split(os.pathsep)[0]  # only what child_env added
    assert env["ROS_DOMAIN_ID"] == "7" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    out = subprocess.run([sys.executable, "-c", "import bringup.recorder, bringup; print(bringup.__file__)"],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).parent == Path(supervisor.__file__).parent
