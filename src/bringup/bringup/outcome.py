"""How a run of run_all ended, in words: dropped messages, bag losses, the node that stalled.

Each function reads what the run left (the nodes' logs, the bag, the world's stall message) and
says it in one line for run_all's summary.
"""

from __future__ import annotations

import re
from pathlib import Path

from bringup import container, supervisor
from bringup import drops as drop_report
from bringup.evaluation import Evaluation
from uav_msgs_py import graph


def collect_drops(children: list[supervisor.Child], evaluation: Evaluation) -> tuple[drop_report.Drops, list[str]]:
    """Every node's dropped messages (``drops:`` line of its log) and the evaluation's own.

    Returns:
        ``({node: {topic: {reason: n}}}, nodes whose log has no drops line)``.
    """
    out: drop_report.Drops = {}
    silent = []
    for c in children:
        try:
            text = c.log_path.read_text(errors="replace")
        except OSError:
            text = ""
        # a container's nodes print one line each, prefixed by the node's name
        for name, got in ([(n, container.member_drops(text, n)) for n in c.members] if c.members
                          else [(c.name, drop_report.parse_drops(text))]):
            if got is None:
                silent.append(name)
            elif got:
                out[name] = got
    own = drop_report.from_counter(evaluation.drops.counts)
    if own:
        out["evaluation"] = own
    return out, silent


def bag_losses(path: Path, uav: str | list[str], n_frames: int) -> str:
    """What a recorded bag lacks: ``''`` when every per-frame topic (of every UAV of ``uav``, one
    token or a team's list) holds one message per frame, else ``'/uav0/tracks 1908 of 3000, ...'``
    (``/clock`` may hold the start-up tick too)."""
    from uav_geoloc_sim import bag

    try:
        counts = bag.topic_counts(path)
    except bag.BagError as exc:
        return f"cannot read it: {exc}"
    short = []
    for name, row in graph.topic_names([uav] if isinstance(uav, str) else uav):
        if row.per_frame and counts.get(name, 0) < n_frames:
            short.append(f"{name} {counts.get(name, 0)} of {n_frames}")
    return ", ".join(short) + (" frames" if short else "")


def name_stalled_nodes(failure: str, roles: dict[str, graph.Presence], team: bool = False,
                       roles_of: dict[str, dict[str, graph.Presence]] | None = None) -> str:
    """A stall message with the node that stopped answering appended (the publisher of each
    topic the world names in it, from the topic table; in a ``team`` a UAV's node is named as
    run_all names its child, ``uav1.path_planner``).  ``roles_of`` (each UAV's roles, when they
    differ: ``--no-planner uav1``) gives a UAV's topic the roles of that UAV."""
    if "stall at frame" not in failure:
        return failure
    named = []
    for topic in dict.fromkeys(_STALL_TOPIC_RE.findall(failure)):
        row = graph.lookup(topic)
        own = roles_of.get(topic.split("/")[1]) if roles_of and row is not None and row.per_uav else None
        node = graph.publisher_node(topic, own or roles)
        if node is not None and team and row is not None and row.per_uav:
            node = f"{topic.split('/')[1]}.{node}"
        if node is not None:
            named.append(f"node '{node}' ({topic})")
    return failure + (f"\n  stopped answering: {', '.join(named)}" if named else "")


_STALL_TOPIC_RE = re.compile(r"(/[A-Za-z0-9_/]+) \((?:nothing received yet|last received)")
