"""The README's topic and parameter tables are the generated ones, its planner listing the example file."""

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


def test_the_planner_listing_is_the_example_file() -> None:
    m = re.search(r"`examples/circle_planner_node.py` flies a 150 m circle round the origin:\n\n```python\n(.*?)```",
                  README, re.S)
    assert m, "README.md has no listing of examples/circle_planner_node.py"
    example = (Path(__file__).resolve().parent.parent / "examples" / "circle_planner_node.py").read_text()
    assert m.group(1).strip() in example, "copy the listing from examples/circle_planner_node.py"
