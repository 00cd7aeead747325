"""The README's topic and parameter tables are the generated ones (the code is the contract)."""

from __future__ import annotations

import re
from pathlib import Path

from uav_geoloc_sim.params import parameter_table
from uav_msgs_py.graph import render_topic_table

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


def _block(name: str) -> str:
    m = re.search(rf"<!-- {name}:begin -->\n(.*?)<!-- {name}:end -->", README, re.S)
    assert m, f"README.md has no {name} block"
    return m.group(1)


def test_the_topic_table_is_generated_from_the_topic_table() -> None:
    assert _block("topic-table") == render_topic_table(), "regenerate: uav_msgs_py.graph.render_topic_table()"


def test_the_parameter_table_is_generated_from_the_declarations() -> None:
    assert _block("parameter-table") == parameter_table(), "regenerate: python -m uav_geoloc_sim.params"
