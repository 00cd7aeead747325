"""DDS domain ids without collisions between processes of this machine.

:func:`allocate` picks an id in a range and holds an exclusive ``flock`` on
``<lock dir>/<id>.lock`` (default ``$TMPDIR/uav_geoloc_domains``) until :meth:`DomainLease.release`
or the process ends (the kernel drops the lock of a dead process: no stale locks).  Two
processes that allocate through here never get the same id.  Of the free ids it takes the one
used longest ago (the lock file's modification time, set when an id is taken and when it is given
back): a domain just given back may still carry the last graph's participants for a while (a
process group being torn down, discovery announcements in flight), and a new graph that matched
those instead of its own nodes would publish its first frame to nobody and stall.  (A holder
killed without :meth:`DomainLease.release` leaves the time it took the id: the id may then come
round sooner, once every id of the range has been used.)  Processes that pick ids some
other way are not seen by the lock; :func:`bringup.run_all` also looks for another graph's
nodes on the domain (:func:`uav_msgs_py.discovery.graph_nodes_present`).
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import random
import tempfile
from dataclasses import dataclass
from pathlib import Path

#: Highest usable ROS_DOMAIN_ID (DESIGN.md: 233 and above fail).
MAX_DOMAIN_ID = 232


def lock_dir() -> Path:
    """Where the lock files live: ``$UAV_DOMAIN_LOCK_DIR`` or ``$TMPDIR/uav_geoloc_domains``."""
    return Path(os.environ.get("UAV_DOMAIN_LOCK_DIR") or Path(tempfile.gettempdir()) / "uav_geoloc_domains")


@dataclass
class DomainLease:
    """A domain id held by this process (its lock file open and locked)."""

    domain_id: int
    fd: int

    def release(self) -> None:
        """Give the id back (idempotent); the lock file's time says when (:func:`allocate`)."""
        if self.fd >= 0:
            with contextlib.suppress(OSError):
                os.utime(self.fd)
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = -1


class NoFreeDomainError(RuntimeError):
    """Every id of the range is held by another process."""


def try_lock(domain_id: int, directory: Path | None = None) -> DomainLease | None:
    """Hold ``domain_id`` if no other process holds it; None otherwise.

    Args:
        domain_id: the id.
        directory: the lock directory (default :func:`lock_dir`, created).

    Returns:
        The lease, or None when another process holds the id.
    """
    d = directory or lock_dir()
    d.mkdir(parents=True, exist_ok=True)
    fd = os.open(d / f"{domain_id}.lock", os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return DomainLease(domain_id, fd)


def _last_used(path: Path) -> float:
    """When the id of lock file ``path`` was last taken or given back (-inf: never)."""
    try:
        return path.stat().st_mtime
    except OSError:
        return -math.inf


def allocate(lo: int = 1, hi: int = MAX_DOMAIN_ID, *, exclude: set[int] | None = None,
             directory: Path | None = None) -> DomainLease:
    """Hold the free domain id of ``lo..hi`` used longest ago (never used first, ties in random
    order; the time of use is the lock file's, see the module).

    Args:
        lo: lowest id (inclusive).
        hi: highest id (inclusive).
        exclude: ids not to take (e.g. found busy by a graph check).
        directory: the lock directory (default :func:`lock_dir`).

    Returns:
        The lease; keep it for as long as the domain is in use.

    Raises:
        NoFreeDomainError: when every id of the range is held or excluded.
    """
    base = directory or lock_dir()
    rng = random.SystemRandom()
    for _, _, d in sorted((_last_used(base / f"{d}.lock"), rng.random(), d)
                          for d in range(lo, hi + 1) if not (exclude and d in exclude)):
        lease = try_lock(d, directory)
        if lease is not None:
            return lease
    raise NoFreeDomainError(f"no free ROS_DOMAIN_ID in {lo}..{hi} (locks in {directory or lock_dir()})")
