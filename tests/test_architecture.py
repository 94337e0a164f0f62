"""The shape of the code the design states (docs/design.md), checked: the tree keeps it as it grows."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO
from source_defaults import numeric_defaults

#: Our code: the two packages and the command line.
SOURCES = sorted([*REPO.glob("metrology/**/*.py"), *REPO.glob("planner/**/*.py"), REPO / "cli.py"])
MAX_MODULE_LINES = 600


def module_name(path: Path, root: Path = REPO) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, modules: set[str], root: Path = REPO) -> set[str]:
    """Every module of ours that ``path`` imports anywhere: at the top, inside functions and classes, under
    ``if TYPE_CHECKING`` (``ast.walk`` over the whole file); relative imports resolved; ``from package
    import submodule`` counts as the submodule."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            subs = {f"{base}.{alias.name}" for alias in node.names} & modules
            found.update(subs or {base})
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {m for m in found if m in modules and m != name}


#: Each package's parts, bottom up: a part (a sub-package, or a module) imports only the parts of tiers
#: before its own (a tuple is a tier of peers, which import neither each other nor those after them).
#: ``measure`` is metrology's front door, ``station`` (the calibration) on it; ``cli`` stands above both
#: packages.
PACKAGE_ORDERS = {
    "metrology": (
        "foundation",
        "reading",
        "fitting",
        "pose",
        "synthetic",
        ("views", "one_scene", "pair_checks"),
        "measure",
        "station",
    ),
    "planner": (
        "model",
        "paths",
        "checking",
        "envs",
        "policy",
        "figures",
        "planning",
        ("evaluation", "record"),
        "archive",
    ),
    # One cylinder's fit: the primitives, the Gauss–Newton kernel, what is built on it, the front door.
    "metrology.fitting": (
        "neighbours",
        ("geometry", "noise", "scoring", "clusters", "unit_mixups", "cylindricity"),
        ("coaxial", "planes", "slices", "crb", "plot", "steps"),
        ("band_ends", "form_columns"),
        ("form", "ransac", "detect_axis", "radius_profile"),
        "form_terms",
        ("trimming", "result", "unseen_form", "detect"),
        ("quality", "least_squares", "scene"),
        "fit",
    ),
}


def import_graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in SOURCES}
    return {name: imported_modules(path, set(modules)) for name, path in modules.items()}


#: Modules the formatter spread past the limit, to be split along their ideas (a ceiling each, meanwhile).
SPLIT_PENDING = {
    "cli.py": 1600,
}


def test_no_module_is_over_600_lines():
    def limit(path):
        return SPLIT_PENDING.get(str(path.relative_to(REPO)), MAX_MODULE_LINES)

    long = {str(p.relative_to(REPO)): n for p in SOURCES if (n := p.read_text().count("\n")) > limit(p)}
    assert not long, long


def test_no_private_name_is_imported_across_modules():
    private = []
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.split(".")[0] in ("metrology", "planner")
            ):
                private += [
                    f"{path.relative_to(REPO)}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
    assert not private, private


def test_the_modules_import_one_way_with_no_circle():
    graph = import_graph()
    state: dict[str, int] = {}

    def visit(name: str, trail: list[str]) -> None:
        state[name] = 1
        for child in sorted(graph[name]):
            if state.get(child) == 1:
                pytest.fail("import circle: " + " → ".join(trail + [name, child]))
            if child not in state:
                visit(child, trail + [name])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    # The layers: the foundation imports nothing else of ours, metrology never the planner.
    for name, children in graph.items():
        if name.startswith("metrology.foundation"):
            assert all(c.startswith("metrology.foundation") for c in children), (name, children)
        if name.startswith("metrology"):
            assert not any(c.startswith("planner") for c in children), (name, children)


def _part(package: str, module: str) -> str | None:
    """The part of ``package`` that ``module`` belongs to (None: outside it, or the package itself)."""
    prefix = package.split(".")
    parts = module.split(".")
    return parts[len(prefix)] if parts[: len(prefix)] == prefix and len(parts) > len(prefix) else None


def _tier(package: str, part: str) -> int:
    for tier, entry in enumerate(PACKAGE_ORDERS[package]):
        if part in ((entry,) if isinstance(entry, str) else entry):
            return tier
    pytest.fail(f"{package}.{part} is not in the order of {package!r} (PACKAGE_ORDERS)")


@pytest.mark.parametrize("package", sorted(PACKAGE_ORDERS))
def test_each_package_s_parts_import_only_those_below_them(package):
    upward = []
    for name, children in import_graph().items():
        part = _part(package, name)
        if part is None:
            continue
        tier = _tier(package, part)  # every part is placed
        for child in children:
            child_part = _part(package, child)
            if child_part is not None and child_part != part and _tier(package, child_part) >= tier:
                upward.append(f"{name} → {child}")
    assert not upward, upward


def test_the_import_reader_sees_imports_inside_functions(tmp_path):
    # The reader the tests above stand on: an import inside a function, a relative one, and one of a
    # submodule through its package all count.
    package = tmp_path / "metrology" / "fitting"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    source = package / "probe.py"
    source.write_text(
        "def late():\n    from metrology.pose import datum\n    from . import geometry\n"
        "    import metrology.reading.io\n"
    )
    modules = {"metrology.pose.datum", "metrology.fitting.geometry", "metrology.reading.io", "metrology.pose"}
    assert module_name(source, tmp_path) == "metrology.fitting.probe"
    assert imported_modules(source, modules, tmp_path) == {
        "metrology.pose.datum",
        "metrology.fitting.geometry",
        "metrology.reading.io",
    }


def test_planning_and_checking_import_neither_gymnasium_nor_torch():
    code = (
        "import sys, planner, planner.checking.paper, planner.checking.vector, planner.planning.front; "
        "from planner import plan_pose; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'gymnasium', 'torch'}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_the_default_measurement_pose_is_the_committed_sample():
    from planner.evaluation.measurement_noise import default_measurement_pose

    assert (
        default_measurement_pose() == REPO / "samples" / "pose.json" and default_measurement_pose().is_file()
    )


#: Options whose default has one statement (``metrology.foundation.options.ScanOptions``,
#: ``planner.planning.options.SearchOptions``): everywhere else the default is derived from there.
STATED_ONCE = {
    "radius_tolerance_mm",
    "mating_plane_mm",
    "mating_plane_offset_mm",
    "n_candidates",
    "beam_width",
}
OPTION_HOMES = {"metrology/foundation/options.py", "planner/planning/options.py"}


def _literal_defaults(tree: ast.AST):
    """(name, line) of each parameter, dataclass field or click option of ``STATED_ONCE`` given a number."""
    yield from ((name, line) for name, line in numeric_defaults(tree) if name in STATED_ONCE)
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            flag = str(node.args[0].value).lstrip("-").replace("-", "_")
            named = {"candidates": "n_candidates"}.get(flag, flag)
            for keyword in node.keywords:
                if (
                    keyword.arg == "default"
                    and named in STATED_ONCE
                    and isinstance(keyword.value, ast.Constant)
                ):
                    yield named, keyword.value.lineno


def test_the_scan_and_search_defaults_are_stated_once():
    restated = [
        f"{path.relative_to(REPO)}:{line} {name}"
        for path in SOURCES
        if str(path.relative_to(REPO)) not in OPTION_HOMES
        for name, line in _literal_defaults(ast.parse(path.read_text()))
    ]
    assert not restated, restated
