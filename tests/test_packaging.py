"""The files a colcon (ament_python) build and `ros2 launch` rely on, checked
against each other: no system ROS is needed to catch a launch file naming an
executable that is not installed, or a module importing a package that
package.xml does not declare."""

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Import name -> rosdep key (rosdistro's rosdep/*.yaml; "-pip" keys install from
# PyPI; None: no key known, pip only, documented in package.xml).
ROSDEP = {
    "rclpy": "rclpy", "rcl_interfaces": "rcl_interfaces", "builtin_interfaces": "builtin_interfaces",
    "geometry_msgs": "geometry_msgs", "nav_msgs": "nav_msgs", "sensor_msgs": "sensor_msgs",
    "std_msgs": "std_msgs", "std_srvs": "std_srvs", "rosgraph_msgs": "rosgraph_msgs",
    "launch": "launch", "launch_ros": "launch_ros", "ament_index_python": "ament_index_python",
    "numpy": "python3-numpy", "numba": "python3-numba", "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "xlsxwriter": "python3-xlsxwriter", "openpyxl": "python3-openpyxl",
    "scipy": "python3-scipy",
    "rosbags": "python3-rosbags-pip",  # rosdistro since 2023 (ros/rosdistro#37795)
    "sdl2": None, "foxglove": None, "pymavlink": None,
    "tqdm": "python3-tqdm", "optuna": None, "dask": None, "bokeh": None,
}


def imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"uuvctl"}


def package_xml():
    root = ET.parse(ROOT / "package.xml").getroot()
    return root, {e.tag: [x.text for x in root.iter(e.tag)] for e in root}


def console_scripts() -> dict[str, str]:
    text = (ROOT / "setup.py").read_text()
    found = re.finditer(r'f?"(\w+|\{PACKAGE\}) = (\{PACKAGE\}[\w.:{}]+)"', text)
    return {m.group(1).replace("{PACKAGE}", "uuvctl"): m.group(2) for m in found}


def test_every_runtime_import_is_declared_in_package_xml():
    root, deps = package_xml()
    declared = set(deps.get("exec_depend", []))
    files = list((ROOT / "uuvctl").rglob("*.py")) + list((ROOT / "launch").glob("*.launch.py"))
    used = set().union(*(imports(f) for f in files))
    unknown = used - set(ROSDEP)
    assert not unknown, f"add a rosdep key for {unknown} to this test and to package.xml"
    missing = {ROSDEP[n] for n in used if ROSDEP[n] is not None} - declared
    assert not missing, f"package.xml lacks exec_depend {missing}"
    assert root.find("name").text == "uuvctl"
    assert root.find("export/build_type").text == "ament_python"


def test_launch_files_start_installed_executables_with_shipped_files():
    scripts = console_scripts()
    assert {"controller", "simulator"} <= set(scripts), scripts
    setup_cfg = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/uuvctl" in setup_cfg and "install_scripts=$base/lib/uuvctl" in setup_cfg
    assert (ROOT / "resource" / "uuvctl").is_file()
    launches = sorted((ROOT / "launch").glob("*.launch.py"))
    assert launches
    for path in launches:
        tree = ast.parse(path.read_text())
        assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
        nodes = [c for c in calls if getattr(c.func, "id", "") == "Node"]
        started = [a for c in calls if getattr(c.func, "id", "") == "start" for a in c.args]
        for call in nodes:
            kw = {k.arg: k.value for k in call.keywords}
            if ast.literal_eval(kw["package"]) == "uuvctl":
                assert ast.literal_eval(kw["executable"]) in scripts, f"{path.name}: {ast.dump(call)}"
            # uuvctl.ros.launching: found before anything starts, and its exit ends the launch.
            assert call in started and getattr(kw.get("on_exit"), "id", "") == "end_launch", ast.dump(call)
    helper = (ROOT / "uuvctl" / "ros" / "launching.py").read_text()
    helper_calls = (n for n in ast.walk(ast.parse(helper)) if isinstance(n, ast.Call))
    for call in (c for c in helper_calls if getattr(c.func, "id", "") == "Node"):
        kw = {k.arg: k.value for k in call.keywords}
        assert getattr(kw.get("on_exit"), "id", "") == "end_launch", ast.dump(call)
        if ast.literal_eval(kw["package"]) == "uuvctl":
            assert ast.literal_eval(kw["executable"]) in scripts, ast.dump(call)
    shared = re.findall(r"get_package_share_directory\('uuvctl'\)\}/([\w/.{}]+)", helper)
    assert shared == ["config/{name}"], shared  # one way to a shipped file: shipped_config(name)
    # Every shipped file a launch names, by shipped_config("..."), also in a default argument.
    texts = [helper] + [path.read_text() for path in launches]
    named = {n for text in texts for n in re.findall(r'(?:shipped_config|params_file_argument)\(\s*"([\w.]+)"', text)}
    named |= set(re.findall(r'def params_file_argument\(default: str = "([\w.]+)"', helper))
    assert {"controller.yaml", "mission.yaml"} <= named, named
    for name in named:
        assert (ROOT / "config" / name).is_file(), f"a launch refers to missing share/uuvctl/config/{name}"
