"""The package's shape: no import cycles (also none hidden in function bodies), modules of a
readable size, data flowing one way (data → model → checks / teaching / grading), and the
README's layout table matching the tree."""

import ast
import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "workshop_lib"
#: "About 500 lines" (issue 10): the longest module may run a little past it.
MAX_MODULE_LINES = 520
#: Which subpackage may import which: data flows one way.
ALLOWED = {
    "data": {"data", "errors"},
    "model": {"data", "model", "errors", "exercises"},
    "checks": {"data", "model", "checks", "errors"},
    "teaching": {"data", "model", "osim", "checks", "teaching", "errors"},
    "osim": {"data", "model", "osim", "errors"},
    "grading": {"data", "model", "osim", "checks", "teaching", "grading", "errors"},
    "delivery": {"data", "model", "osim", "checks", "teaching", "grading", "delivery", "errors"},
}


def module_name(path):
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(name):
    return (ROOT / Path(*name.split(".")) / "__init__.py").is_file()


def exists(name):
    return is_package(name) or (ROOT / Path(*name.split("."))).with_suffix(".py").is_file()


@functools.lru_cache(maxsize=None)
def imports_of(path):
    """Every workshop_lib module that ``path`` imports, at the top or inside any function
    (parsed once per test run: two tests walk the same files)."""
    return frozenset(imports_in(path.read_text(encoding="utf-8"), module_name(path),
                                path.name == "__init__.py"))


def imports_in(source, name, is_init=False):
    """The workshop_lib modules that ``source`` (the module ``name``) imports."""
    package = name if is_init else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names
                         if alias.name.split(".")[0] == "workshop_lib")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "workshop_lib":
                continue
            for alias in node.names:
                # `from pkg import submodule` imports the submodule, not the package's names.
                candidate = f"{target}.{alias.name}"
                found.add(candidate if exists(candidate) else target)
    found.discard(name)
    return found


def import_graph():
    return {module_name(path): imports_of(path) for path in PACKAGE.rglob("*.py")}


def test_no_import_cycles():
    graph = import_graph()
    # Depth-first search for a back edge; report the cycle it closes.
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if state.get(target) == "open":
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_walker_sees_imports_inside_functions():
    """An import hidden in a function body is an edge like any other."""
    source = "def f():\n    from ..model import chain\n    from . import formats\n"
    assert imports_in(source, "workshop_lib.data.reading") == {
        "workshop_lib.model.chain", "workshop_lib.data.formats"}


def test_data_flows_one_way():
    wrong = []
    for module, targets in import_graph().items():
        parts = module.split(".")
        if len(parts) < 3 or parts[1] not in ALLOWED:
            continue
        for target in targets:
            area = target.split(".")[1] if "." in target else "workshop_lib"
            if area not in ALLOWED[parts[1]]:
                wrong.append(f"{module} imports {target}")
    assert not wrong, wrong


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(
    p.relative_to(ROOT)))
def test_modules_stay_readable(path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_MODULE_LINES, f"{path.name}: {lines} lines; split it by job"


def test_the_students_file_is_alone_with_the_entry_points():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert top == ["__init__.py", "__main__.py", "cli.py", "errors.py", "exercises.py"]


def test_readme_layout_table_matches_the_tree():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Layout"):]
    named = set(re.findall(r"^\| `([\w/.]+)` \|", section, re.M))
    for entry in named:
        assert (ROOT / entry.rstrip("/")).exists(), f"README names {entry}, not in the tree"
    subpackages = {f"workshop_lib/{p.parent.name}/" for p in PACKAGE.glob("*/__init__.py")}
    missing = subpackages - named
    assert not missing, f"README's layout table lacks {sorted(missing)}"


def test_contributing_lists_every_module():
    """CONTRIBUTING's layout table names each module of workshop_lib/, and only those."""
    text = (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    section = text[text.index("## The layout"):text.index("\n## ", text.index("## The layout") + 1)]
    listed = re.findall(r"^\| `(workshop_lib/[\w/]+\.py)` \|", section, re.M)
    assert len(listed) == len(set(listed)), "a module is listed twice"
    tree = {str(path.relative_to(ROOT)) for path in PACKAGE.rglob("*.py")
            if path.name != "__init__.py"}
    assert not tree - set(listed), f"CONTRIBUTING does not list {sorted(tree - set(listed))}"
    assert not set(listed) - tree, f"CONTRIBUTING lists {sorted(set(listed) - tree)}"


def test_contributing_says_how_to_add_a_command_and_an_exercise():
    text = (ROOT / "CONTRIBUTING.md").read_text(encoding="utf-8")
    assert "## Adding a command" in text and "`COMMANDS`" in text
    assert "## Adding an exercise" in text and "ExerciseSpec(" in text


def test_the_type_gate_covers_the_package_and_ci_runs_it():
    """mypy --check-untyped-defs over the whole of workshop_lib ([tool.mypy] in
    pyproject.toml), run by .ci/run (under set -e: an error fails CI). The run itself is
    .ci/run's alone: no test runs mypy again after it."""
    tomllib = pytest.importorskip("tomllib", reason="tomllib is standard from Python 3.11")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert config["files"] == ["workshop_lib"]
    assert config["check_untyped_defs"] is True
    ci = (ROOT / ".ci" / "run").read_text()
    assert "\nset -euo pipefail\n" in ci and "\nmypy\n" in ci


def test_pyproject_dependencies_match_requirements():
    tomllib = pytest.importorskip("tomllib", reason="tomllib is standard from Python 3.11")

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = set(project["dependencies"]) | set(project["optional-dependencies"]["dev"])
    def listed(name):
        lines = {line.split("#")[0].strip()
                 for line in (ROOT / name).read_text(encoding="utf-8").splitlines()}
        return {line for line in lines if line and not line.startswith(("-e", "-r", "./"))}

    # Students get what the workbook needs, the tests what they add (requirements-dev.txt).
    assert set(project["dependencies"]) == listed("requirements.txt")
    assert set(project["optional-dependencies"]["dev"]) == listed("requirements-dev.txt")
    assert declared == listed("requirements.txt") | listed("requirements-dev.txt")
    msk = {line.strip() for line in (ROOT / "requirements-msk.txt").read_text().splitlines()
           if line.strip() and not line.startswith("#")}
    assert set(project["optional-dependencies"]["msk"]) == msk


def test_the_default_test_run_is_the_fast_one(request):
    """`python -m pytest` leaves the slow end-to-end tests out; the notebooks' nbval cells are
    among them; .ci/run runs both sets."""
    tomllib = pytest.importorskip("tomllib", reason="tomllib is standard from Python 3.11")
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"][
        "ini_options"]
    assert "-m 'not slow'" in options["addopts"]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "\npython -m pytest\n" in ci and "\npython -m pytest -m slow\n" in ci


def test_a_missing_dataset_is_reported_with_where_it_was_looked_for(request):
    # The root conftest.py as pytest loaded it ("import conftest" would be ambiguous).
    root_conftest = next(plugin for plugin in request.config.pluginmanager.get_plugins()
                         if getattr(plugin, "__file__", None) == str(ROOT / "conftest.py"))

    message = root_conftest.DATA_MISSING
    for place in ("./Input_data", "$WORKSHOP_DATA", "../shared/Input_data"):
        assert place in message, message
    assert root_conftest.CANDIDATES[0][1] == ROOT / "Input_data"
