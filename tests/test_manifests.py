"""Every package.xml declares what its code imports, so rosdep can install it (issue 12 item 3).

On a real ROS 2 Jazzy machine

    PIP_BREAK_SYSTEM_PACKAGES=1 rosdep install --from-paths src msgs --ignore-src --rosdistro jazzy -y

must bring everything the packages import. This test reads the code with ``ast`` (no ROS
import needed) and checks, for every package under src/ and msgs/:

* each top-level module imported by its Python files (the package's own module dir and any
  other file except setup.py; imports under ``if TYPE_CHECKING``, inside functions and in
  try/except ImportError fallbacks count as well; standard-library modules do not) maps to a
  rosdep key declared in its package.xml: ``exec_depend``/``depend`` for runtime code,
  ``test_depend`` or stronger for test/ files;
* modules imported by name at run time count too: ``importlib.import_module("literal")``,
  ``get_package_share_directory("literal")``, the ``NodeSpec`` module/package of the launcher;
  in runtime code also the package of every ROS type name spelled out
  (``"nav_msgs/msg/Odometry"``: the topic table ftc_common.topics.TOPIC_TYPES), of the type of
  every topic constant used (``topics.IMU``: the stage specs and nodes talk sensor_msgs/Imu
  there, the stage executor of ftc_common imports it by name) and, for every caller of
  ``message_class``, the packages of all of TOPIC_TYPES (the recorder and replay);
* modules without a rosdep key that installs a system package are pip requirements, pinned in
  requirements/system-ros-extra.txt at the version of requirements/ros-jazzy-venv.lock.txt
  (that file lists exactly those), and a package.xml that needs one without any rosdep key
  says so in a comment;
* nothing declared is stale: each dependency is used, or justified below;
* msgs/ftc_msgs declares (as ``depend``) the packages its .msg/.srv fields use, and names
  them in CMakeLists.txt;
* the repository's own tests/ need nothing that neither a package.xml nor the pip file brings.

Mapping table: ROS_PACKAGES and PYTHON_DEPS below (project packages map to themselves). Rosdep
keys were checked against ros/rosdistro rosdep/python.yaml and base.yaml (python.yaml as of
commit b045bb7, 2026-08-14) and jazzy/distribution.yaml. A module not in the table fails with
a message saying where to add it.
"""
from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = sorted(p.parent for p in [*ROOT.glob("src/*/package.xml"), *ROOT.glob("msgs/*/package.xml")])
PIP_FILE = ROOT / "requirements" / "system-ros-extra.txt"
LOCK_FILE = ROOT / "requirements" / "ros-jazzy-venv.lock.txt"
TOPICS_PY = ROOT / "src" / "ftc_common" / "ftc_common" / "topics.py"


class Dep(NamedTuple):
    key: str | None   # rosdep key; None: rosdistro has none (then it's a pip requirement only)
    pip: str | None   # PyPI distribution pinned in system-ros-extra.txt: set when the rosdep
                      # key (if any) does not install a system (apt) package
    why: str


#: ROS 2 Jazzy packages: a released package is its own rosdep key (jazzy/distribution.yaml:
#: rclpy from repository rclpy; std_msgs, geometry_msgs, nav_msgs, sensor_msgs, diagnostic_msgs
#: from common_interfaces; builtin_interfaces, rcl_interfaces, rosgraph_msgs from
#: rcl_interfaces; ament_index_python from ament_index; tf2_msgs from geometry2).
ROS_PACKAGES = ("rclpy", "std_msgs", "geometry_msgs", "nav_msgs", "sensor_msgs", "diagnostic_msgs",
                "builtin_interfaces", "rcl_interfaces", "rosgraph_msgs", "ament_index_python",
                "tf2_msgs")

#: Python (PyPI) modules -> rosdep keys of rosdistro rosdep/python.yaml.
PYTHON_DEPS: dict[str, Dep] = {
    "numpy": Dep("python3-numpy", None, "python.yaml: ubuntu python3-numpy"),
    "scipy": Dep("python3-scipy", None, "python.yaml: ubuntu python3-scipy"),
    "yaml": Dep("python3-yaml", None, "python.yaml: ubuntu python3-yaml (PyYAML)"),
    "matplotlib": Dep("python3-matplotlib", None, "python.yaml: ubuntu python3-matplotlib"),
    "pytest": Dep("python3-pytest", None, "python.yaml: ubuntu python3-pytest"),
    "numba": Dep("python3-numba", None, "python.yaml: debian/ubuntu python3-numba (apt, pulls llvmlite)"),
    "sklearn": Dep("python3-sklearn", None, "python.yaml: ubuntu python3-sklearn (scikit-learn)"),
    "joblib": Dep("python3-joblib", None, "python.yaml: ubuntu python3-joblib"),
    "rosbags": Dep("python3-rosbags-pip", "rosbags",
                   "python.yaml: python3-rosbags-pip, installed by rosdep with pip (unpinned); "
                   "no Debian package, so pinned in system-ros-extra.txt"),
    "mcap_ros2": Dep("mcap-ros2-support", "mcap-ros2-support",
                     "python.yaml: mcap-ros2-support, a pip-installer key; pinned in system-ros-extra.txt"),
    "mcap": Dep(None, "mcap", "no rosdep key (python.yaml has only mcap-ros2-support); pip requirement"),
    "threadpoolctl": Dep(None, "threadpoolctl",
                         "no rosdep key in python.yaml/base.yaml (Ubuntu ships python3-threadpoolctl, "
                         "but rosdep cannot name it); pip requirement"),
    # optional extras: imported only by an opt-in feature, pinned in requirements/<extra>.txt,
    # installed on first use or by scripts/setup --with-<extra>; not a dependency of the package
    "distributed": Dep(None, None, "optional extra requirements/cluster.txt "
                       "(scripts/ftc campaign --backend dask)"),
}
#: optional extra module -> its requirements file (every one documented in the package.xml)
OPTIONAL = {"distributed": ROOT / "requirements" / "cluster.txt"}

#: Declared dependencies that no import shows, and why they belong.
JUSTIFIED = {
    # a package whose setup.py installs node executables runs them on rclpy (its *_node
    # modules spin through ftc_common.stage_node / ros_io)
    "rclpy": lambda pkg: bool(console_scripts(pkg)),
    # the message package: build tools and generator/runtime of rosidl interfaces
    "ament_cmake": lambda pkg: build_type(pkg) == "ament_cmake",
    "rosidl_default_generators": lambda pkg: bool(interface_files(pkg)),
    "rosidl_default_runtime": lambda pkg: bool(interface_files(pkg)),
}

RUNTIME_TAGS = ("depend", "exec_depend")
TEST_TAGS = RUNTIME_TAGS + ("test_depend",)
DEP_TAGS = ("depend", "build_depend", "build_export_depend", "buildtool_depend",
            "buildtool_export_depend", "exec_depend", "test_depend", "doc_depend")
ROS_TYPE_NAME = re.compile(r"([a-z][a-z0-9_]*)/(?:msg|srv|action)/[A-Z][A-Za-z0-9]*")
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}


# ---- reading the packages ----------------------------------------------------------------

@cache
def manifest(pkg: Path) -> ET.Element:
    return ET.parse(pkg / "package.xml").getroot()


def name(pkg: Path) -> str:
    return manifest(pkg).findtext("name")


@cache
def project_packages() -> frozenset[str]:
    return frozenset(name(p) for p in PACKAGE_DIRS)


def declared(pkg: Path, tags=DEP_TAGS) -> list[str]:
    return [e.text.strip() for tag in tags for e in manifest(pkg).findall(tag)]


def build_type(pkg: Path) -> str | None:
    return manifest(pkg).findtext("export/build_type")


def interface_files(pkg: Path) -> list[Path]:
    return sorted([*pkg.glob("msg/*.msg"), *pkg.glob("srv/*.srv"), *pkg.glob("action/*.action")])


def console_scripts(pkg: Path) -> list[str]:
    setup = pkg / "setup.py"
    if not setup.exists():
        return []
    return [n.value for n in ast.walk(ast.parse(setup.read_text()))
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and re.fullmatch(r"\s*[\w.-]+\s*=\s*[\w.]+:\w+\s*", n.value)]


def python_files(pkg: Path) -> list[Path]:
    return sorted(p for p in pkg.rglob("*.py")
                  if p.name != "setup.py" and "__pycache__" not in p.parts)


def is_test(pkg: Path, path: Path) -> bool:
    return path.relative_to(pkg).parts[0] == "test"


@cache
def topic_packages() -> dict[str, str]:
    """{topic constant of ftc_common.topics (e.g. "IMU"): package of its type in TOPIC_TYPES}."""
    for node in ast.walk(ast.parse(TOPICS_PY.read_text())):
        target = node.target if isinstance(node, ast.AnnAssign) else (
            node.targets[0] if isinstance(node, ast.Assign) else None)
        if isinstance(target, ast.Name) and target.id == "TOPIC_TYPES":
            return {k.id: v.value.split("/")[0] for k, v in zip(node.value.keys, node.value.values)
                    if isinstance(k, ast.Name)}
    raise AssertionError(f"no TOPIC_TYPES in {TOPICS_PY}")


def _call_name(call: ast.Call) -> str | None:
    f = call.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def _const_str(node: ast.AST | None) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def local_modules(directory: Path) -> set[str]:
    """Helper modules a test directory imports by plain name (pytest puts it on sys.path)."""
    return {p.stem for p in directory.rglob("*.py")} | {p.name for p in directory.rglob("*") if p.is_dir()}


def imported_modules(path: Path, local: set[str] = frozenset(), runtime: bool = True) -> set[str]:
    """Top-level non-stdlib modules ``path`` imports, statically or by name (see module doc),
    less those in ``local``. Type names and topics count in ``runtime`` code only (tests spell
    made-up types, and name topics without subscribing)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    mods: set[str] = set()
    defines_message_class = any(isinstance(n, ast.FunctionDef) and n.name == "message_class"
                                for n in ast.walk(tree))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
            if runtime and node.module == "ftc_common.topics":
                mods.update(topic_packages().get(a.name, "") for a in node.names)
        elif (runtime and isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
              and node.value.id == "topics"):   # topics.IMU: the node talks sensor_msgs/Imu
            mods.add(topic_packages().get(node.attr, ""))
        elif isinstance(node, ast.Call):
            call = _call_name(node)
            if call in ("import_module", "get_package_share_directory", "__import__") and node.args:
                mods.add(_const_str(node.args[0]) or "")
            elif call == "NodeSpec":   # NodeSpec(name, package, config_file, module, cls, ...)
                mods.update(_const_str(a) or "" for a in node.args[1:4:2])
                mods.update(_const_str(k.value) or "" for k in node.keywords
                            if k.arg in ("package", "module"))
            elif call == "message_class" and not defines_message_class:
                mods.update(topic_packages().values())
        elif runtime and isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = ROS_TYPE_NAME.fullmatch(node.value)   # e.g. "nav_msgs/msg/Odometry"
            if m:
                mods.add(m.group(1))
    tops = {m.split(".")[0] for m in mods if m}
    return {m for m in tops if m not in sys.stdlib_module_names and m not in local}


def dep_of(module: str) -> Dep:
    if module in project_packages() or module in ROS_PACKAGES:
        return Dep(module, None, "ROS package: its own rosdep key")
    if module in PYTHON_DEPS:
        return PYTHON_DEPS[module]
    raise AssertionError(
        f"module {module!r} is not in the mapping table of tests/test_manifests.py: look up its "
        "rosdep key in rosdistro rosdep/python.yaml (or base.yaml), add it to PYTHON_DEPS (or "
        "ROS_PACKAGES), and declare it in the package.xml")


@cache
def required(pkg: Path) -> dict[str, dict[str, set[str]]]:
    """{"runtime"|"test": {module: files}} for the package's Python code (own module excluded)."""
    out: dict[str, dict[str, set[str]]] = {"runtime": {}, "test": {}}
    test_local = local_modules(pkg / "test") if (pkg / "test").is_dir() else set()
    for path in python_files(pkg):
        kind = "test" if is_test(pkg, path) else "runtime"
        for mod in imported_modules(path, test_local if kind == "test" else set(), kind == "runtime"):
            if mod != name(pkg):
                out[kind].setdefault(mod, set()).add(str(path.relative_to(ROOT)))
    return out


@cache
def interface_deps(pkg: Path) -> dict[str, set[str]]:
    """Packages named by the fields of the package's .msg/.srv/.action files."""
    out: dict[str, set[str]] = {}
    for path in interface_files(pkg):
        for line in path.read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if not line or line == "---":
                continue
            ftype = re.sub(r"\[.*\]$", "", line.split()[0])
            ftype = re.sub(r"<=\d+$", "", ftype)   # bounded strings
            if ftype in PRIMITIVES:
                continue
            if "/" in ftype:
                out.setdefault(ftype.split("/")[0], set()).add(path.name)
            elif not (pkg / "msg" / f"{ftype}.msg").exists() and ftype not in ("time", "duration"):
                raise AssertionError(f"{path}: unknown field type {ftype!r}")
    return out


def package_ids():
    return [p.name for p in PACKAGE_DIRS]


# ---- the checks ----------------------------------------------------------------------------

def test_every_package_is_found():
    assert {"ftc_msgs", "ftc_common", "vehicle_sim", "ftc_tools"} <= {name(p) for p in PACKAGE_DIRS}
    for pkg in PACKAGE_DIRS:
        assert name(pkg) == pkg.name, f"{pkg}/package.xml: <name> differs from the directory"


@pytest.mark.parametrize("pkg", PACKAGE_DIRS, ids=package_ids())
def test_manifest_is_format3_and_plain(pkg):
    root = manifest(pkg)
    assert root.get("format") == "3", f"{pkg}/package.xml: use <package format=\"3\">"
    expect = "ament_python" if (pkg / "setup.py").exists() else "ament_cmake"
    assert build_type(pkg) == expect, f"{pkg}/package.xml: <build_type> should be {expect}"
    deps = declared(pkg)
    dupes = sorted({d for d in deps if deps.count(d) > 1})
    assert not dupes, f"{pkg}/package.xml declares {dupes} more than once"


@pytest.mark.parametrize("pkg", PACKAGE_DIRS, ids=package_ids())
def test_imports_are_declared(pkg):
    runtime, test = set(declared(pkg, RUNTIME_TAGS)), set(declared(pkg, TEST_TAGS))
    missing = []
    for kind, have in (("runtime", runtime), ("test", test)):
        for mod, files in sorted(required(pkg)[kind].items()):
            dep = dep_of(mod)
            if dep.key is None:
                continue   # pip-only: see test_pip_only_modules_are_documented
            if dep.key not in have:
                tag = "exec_depend" if kind == "runtime" else "test_depend"
                missing.append(f"<{tag}>{dep.key}</{tag}>  ({mod}: {', '.join(sorted(files))})")
    assert not missing, f"{pkg}/package.xml lacks:\n  " + "\n  ".join(missing)


#: the packages whose code may use the simulator: itself and the offline tools (headless
#: runner, campaigns, launcher); the controller stack runs on any vehicle (docs/vehicle-interface.md)
SIMULATOR_USERS = frozenset({"vehicle_sim", "ftc_tools"})


@pytest.mark.parametrize("pkg", PACKAGE_DIRS, ids=package_ids())
def test_only_the_simulator_and_the_tools_import_the_simulator(pkg):
    """No module of a controller-side package imports vehicle_sim, nor does its manifest need
    it at run time (its tests may drive the simulator: a test_depend)."""
    if name(pkg) in SIMULATOR_USERS:
        return
    users = sorted(required(pkg)["runtime"].get("vehicle_sim", set()))
    assert not users, f"{name(pkg)} imports vehicle_sim in {', '.join(users)}"
    assert "vehicle_sim" not in declared(pkg, RUNTIME_TAGS), \
        f"{pkg}/package.xml: vehicle_sim may only be a <test_depend>"


@pytest.mark.parametrize("pkg", PACKAGE_DIRS, ids=package_ids())
def test_pip_only_modules_are_documented(pkg):
    xml_text = (pkg / "package.xml").read_text()
    comments = " ".join(re.findall(r"<!--(.*?)-->", xml_text, flags=re.S))
    pins = pip_pins()
    for kind in ("runtime", "test"):
        for mod in sorted(required(pkg)[kind]):
            dep = dep_of(mod)
            if dep.pip is not None:
                assert normalise(dep.pip) in pins, (
                    f"{pkg.name} imports {mod}: pin {dep.pip} in {PIP_FILE.relative_to(ROOT)} ({dep.why})")
            if mod in OPTIONAL:
                extra = OPTIONAL[mod]
                assert normalise(mod) in _pins(extra), f"{mod}: pin it in {extra.relative_to(ROOT)}"
                assert mod in comments and extra.name in comments, (
                    f"{pkg.name} imports the optional {mod}: say so in a package.xml comment "
                    f"naming {extra.name}")
                continue
            if dep.key is None:
                assert mod in comments and "system-ros-extra.txt" in comments, (
                    f"{pkg}/package.xml: {mod} has no rosdep key; say in a comment that it is a pip "
                    f"requirement in requirements/system-ros-extra.txt")


@pytest.mark.parametrize("pkg", PACKAGE_DIRS, ids=package_ids())
def test_no_stale_dependencies(pkg):
    used = {dep_of(m).key for kind in ("runtime", "test") for m in required(pkg)[kind]}
    used |= set(interface_deps(pkg))
    stale = [d for d in declared(pkg)
             if d not in used and not (d in JUSTIFIED and JUSTIFIED[d](pkg))]
    assert not stale, (f"{pkg}/package.xml declares {stale}, which nothing in the package uses; "
                       "remove them or justify them in JUSTIFIED of tests/test_manifests.py")


@pytest.mark.parametrize("pkg", [p for p in PACKAGE_DIRS if interface_files(p)],
                         ids=[p.name for p in PACKAGE_DIRS if interface_files(p)])
def test_interface_package_declares_field_packages(pkg):
    depend = set(declared(pkg, ("depend",)))
    build = depend | set(declared(pkg, ("build_depend",)))
    run = depend | set(declared(pkg, ("exec_depend",)))
    uses = interface_deps(pkg)
    for dep, files in sorted(uses.items()):
        assert dep in build and dep in run, (
            f"{pkg}/package.xml: <depend>{dep}</depend> (used by {', '.join(sorted(files))})")
    assert "rosidl_default_generators" in declared(pkg, ("buildtool_depend",))
    assert "rosidl_default_runtime" in declared(pkg, ("exec_depend",))
    assert manifest(pkg).findtext("member_of_group") == "rosidl_interface_packages"
    cmake = (pkg / "CMakeLists.txt").read_text()
    listed = re.search(r"DEPENDENCIES\s+([^)]*)\)", cmake)
    listed = set(listed.group(1).split()) if listed else set()
    for dep in uses:
        assert re.search(rf"find_package\(\s*{dep}\s+REQUIRED", cmake), (
            f"{pkg}/CMakeLists.txt: find_package({dep} REQUIRED)")
        assert dep in listed, f"{pkg}/CMakeLists.txt: rosidl_generate_interfaces(... DEPENDENCIES {dep})"


def test_project_dependencies_have_no_cycle():
    graph = {name(p): {d for d in declared(p) if d in project_packages() and d != name(p)}
             for p in PACKAGE_DIRS}
    done: set[str] = set()

    def visit(node: str, trail: tuple[str, ...]) -> None:
        assert node not in trail, "dependency cycle: " + " -> ".join(trail + (node,))
        if node not in done:
            for nxt in graph[node]:
                visit(nxt, trail + (node,))
            done.add(node)

    for pkg in graph:
        visit(pkg, ())


# ---- the pip requirements of a system ROS machine -----------------------------------------

def normalise(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for raw in path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)\s*(;.*)?", line)   # optional env marker
        assert m, f"{path.relative_to(ROOT)}: {raw!r} is not an exact 'name==version' pin"
        assert normalise(m.group(1)) not in pins, f"{path.relative_to(ROOT)}: {m.group(1)} twice"
        pins[normalise(m.group(1))] = m.group(2)
    return pins


@cache
def pip_pins() -> dict[str, str]:
    return _pins(PIP_FILE)


def repo_test_modules() -> dict[str, set[str]]:
    """Modules the repository's integration tests (tests/, not a package) import."""
    out: dict[str, set[str]] = {}
    local = local_modules(ROOT / "tests")
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for mod in imported_modules(path, local, runtime=False):
            if mod not in project_packages():
                out.setdefault(mod, set()).add(path.name)
    return out


def test_repo_tests_need_nothing_undeclared():
    keys = {d for p in PACKAGE_DIRS for d in declared(p)}
    for mod, files in sorted(repo_test_modules().items()):
        dep = dep_of(mod)
        if mod in OPTIONAL:
            continue        # an optional extra: its test installs it (test_pip_only_modules_...)
        if dep.pip is None:
            assert dep.key in keys, (
                f"tests/ ({', '.join(sorted(files))}) import {mod}: no package declares {dep.key}")


#: Tools the project runs but does not import (no rosdep key either), pinned in the pip file.
PIP_TOOLS = {"ruff"}    # scripts/test's linter


def test_pip_file_lists_exactly_the_pip_only_modules_pinned_as_the_lock():
    pins, lock = pip_pins(), _pins(LOCK_FILE)
    for tool in PIP_TOOLS:
        assert tool in pins and lock.get(tool) == pins.pop(tool), (
            f"{PIP_FILE.relative_to(ROOT)} and {LOCK_FILE.relative_to(ROOT)} pin the tool {tool} alike")
    wanted = {normalise(dep_of(m).pip): m
              for m in {m for p in PACKAGE_DIRS for kind in ("runtime", "test") for m in required(p)[kind]}
              | set(repo_test_modules())
              if dep_of(m).pip is not None}
    assert set(pins) == set(wanted), (
        f"{PIP_FILE.relative_to(ROOT)} should list exactly {sorted(wanted)} (the imported modules "
        f"without a rosdep key that installs a system package); it lists {sorted(pins)}")
    for dist, version in pins.items():
        assert lock.get(dist) == version, (
            f"{PIP_FILE.relative_to(ROOT)}: {dist}=={version}, but {LOCK_FILE.relative_to(ROOT)} "
            f"pins {dist}=={lock.get(dist)}")
