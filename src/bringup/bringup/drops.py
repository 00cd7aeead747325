"""Dropped messages of a run: every node's counts per topic and reason, from its log.

Every node prints one line at shutdown, ``drops: {"<topic>": {"<reason>": n}}`` (JSON, possibly
after a logger prefix such as ``[INFO] [...] [tracker]:``); :func:`parse_drops` reads the last
such line of a log.  :func:`format_drops` is the run summary's text; the ``--summary-json``
holds the same mapping under ``"drops"``: ``{node: {topic: {reason: n}}}``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any

#: ``{node: {topic: {reason: count}}}``.
Drops = dict[str, dict[str, dict[str, int]]]

_LINE_RE = re.compile(r"drops: (\{.*\})\s*$")


def _clean(doc: Any) -> dict[str, dict[str, int]]:
    """``{topic: {reason: n}}`` with positive integer counts only (a bare count is 'malformed')."""
    out: dict[str, dict[str, int]] = {}
    if not isinstance(doc, Mapping):
        return out
    for topic, reasons in doc.items():
        if isinstance(reasons, int) and not isinstance(reasons, bool):
            reasons = {"malformed": reasons}
        if not isinstance(reasons, Mapping):
            continue
        kept = {str(r): int(n) for r, n in reasons.items()
                if isinstance(n, int) and not isinstance(n, bool) and n > 0}
        if kept:
            out[str(topic)] = kept
    return out


def parse_drops(text: str) -> dict[str, dict[str, int]] | None:
    """The counts of the last ``drops: {...}`` line of a node's log.

    Args:
        text: the log.

    Returns:
        ``{topic: {reason: n}}`` (zeros left out), or None when the log has no such line
        (an old node, or one that died before its shutdown).
    """
    for line in reversed(text.splitlines()):
        m = _LINE_RE.search(line)
        if m:
            try:
                return _clean(json.loads(m.group(1)))
            except ValueError:
                continue
    return None


def from_counter(counts: Mapping[str, Any]) -> dict[str, dict[str, int]]:
    """An in-process drop counter's ``counts`` (``{topic: n}`` or ``{topic: {reason: n}}``) as
    ``{topic: {reason: n}}``."""
    return _clean(dict(counts))


def total(drops: Drops) -> int:
    """Every dropped message of a run."""
    return sum(n for topics in drops.values() for reasons in topics.values() for n in reasons.values())


def format_drops(drops: Drops, missing: list[str] | None = None) -> str:
    """The run summary's lines: ``Dropped messages: none`` or one line per node and topic.

    Args:
        drops: ``{node: {topic: {reason: n}}}``.
        missing: nodes whose log had no ``drops:`` line (named, so that "none" is never claimed
            for a node that did not report).

    Returns:
        The text (no trailing newline).
    """
    lines = []
    for node, topics in sorted(drops.items()):
        for topic, reasons in sorted(topics.items()):
            what = ", ".join(f"{r} {n}" for r, n in sorted(reasons.items()))
            lines.append(f"  {node}: {topic}: {what}")
    head = f"Dropped messages: {total(drops)}" if lines else "Dropped messages: none"
    if missing:
        head += f" (no drop report from: {', '.join(missing)})"
    return "\n".join([head, *lines])
