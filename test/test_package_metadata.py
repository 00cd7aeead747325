"""Every package declares what it imports: ROS packages in package.xml, Python distributions in
setup.py (install_requires), so `colcon build`, `rosdep` and `pip install` see the same graph."""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: import name -> (PyPI distribution for setup.py, rosdep key for package.xml); None: not needed there.
KNOWN: dict[str, tuple[str | None, str | None]] = {
    "numpy": ("numpy", "python3-numpy"),
    "scipy": ("scipy", "python3-scipy"),
    "yaml": ("PyYAML", "python3-yaml"),
    "matplotlib": ("matplotlib", "python3-matplotlib"),
    "tqdm": ("tqdm", "python3-tqdm"),
    "psutil": ("psutil", "python3-psutil"),
    "rosbags": ("rosbags", None),  # pip only: no rosdep key
    "mcap": ("mcap", None),
    "distributed": ("distributed", None),
    "dask": ("dask", None),
    "websockets": ("websockets", None),
    "foxglove": ("foxglove-sdk", None),
}
#: ROS packages come from the ROS install (wheels here): package.xml only.
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "rosgraph_msgs", "std_msgs", "sensor_msgs",
                "nav_msgs", "geometry_msgs", "visualization_msgs", "tf2_msgs", "ament_index_python"}


def _packages() -> list[Path]:
    """The Python (ament_python) packages; src/tf2_msgs is an ament_cmake interface package."""
    return sorted(p.parent for p in [*ROOT.glob("src/*/package.xml"), *ROOT.glob("*/package.xml")]
                  if (p.parent / "setup.py").exists())


def _imports(pkg_dir: Path) -> set[str]:
    names: set[str] = set()
    for path in (pkg_dir / pkg_dir.name).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"__future__", pkg_dir.name}


def _declared_xml(pkg_dir: Path) -> set[str]:
    text = (pkg_dir / "package.xml").read_text()
    return set(re.findall(r"<(?:exec_)?depend>([^<]+)</(?:exec_)?depend>", text))


def _declared_setup(pkg_dir: Path) -> set[str]:
    tree = ast.parse((pkg_dir / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return {re.split(r"[<>=!~\[ ]", ast.literal_eval(e))[0] for e in node.value.elts}  # type: ignore[attr-defined]
    return set()


@pytest.mark.parametrize("pkg_dir", _packages(), ids=lambda p: p.name)
def test_every_import_is_declared(pkg_dir):
    project = {p.name for p in _packages()}
    xml, setup = _declared_xml(pkg_dir), _declared_setup(pkg_dir)
    missing: list[str] = []
    for name in sorted(_imports(pkg_dir)):
        if name in project:
            if name not in xml:
                missing.append(f"package.xml: <exec_depend>{name}</exec_depend>")
            if name not in setup:
                missing.append(f"setup.py install_requires: {name!r}")
        elif name in ROS_PACKAGES:
            if name not in xml:
                missing.append(f"package.xml: <exec_depend>{name}</exec_depend>")
        elif name in KNOWN:
            dist, key = KNOWN[name]
            if dist and dist not in setup:
                missing.append(f"setup.py install_requires: {dist!r} (imported as {name})")
            if key and key not in xml:
                missing.append(f"package.xml: <exec_depend>{key}</exec_depend>")
        else:
            missing.append(f"unknown import {name!r}: add it to this test's tables and declare it")
    assert not missing, f"{pkg_dir.name} imports what it does not declare:\n" + "\n".join(missing)


def test_packages_are_found():
    assert {"uav_msgs_py", "uav_tracker", "uav_planner", "uav_geoloc_sim"} <= {p.name for p in _packages()}
