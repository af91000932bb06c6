"""The dependency rule, read from the imports (docs/architecture.md): shared code at the bottom, the flight
code importing neither the plant nor the ground station, tools on top, and no import cycle between folders."""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("auv_common", "firmware_py", "sitl", "gcs")
TOOLS = ("firmware_py.design", "firmware_py.bench", "firmware_py.bench_loop", "sitl.bench", "sitl.hil_bench")


def _module(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports() -> dict[str, set[str]]:
    """module -> every module it imports (at any depth of the file, relative imports resolved)."""
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in (REPO / pkg).rglob("*.py"):
            mod = _module(path)
            base = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
            found = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(a.name for a in node.names)
                elif isinstance(node, ast.ImportFrom):
                    if node.level:
                        root = base.split(".")
                        root = root[:len(root) - node.level + 1]
                        target = ".".join(root + ([node.module] if node.module else []))
                    else:
                        target = node.module
                    found.add(target)
                    found.update(f"{target}.{a.name}" for a in node.names)
            out[mod] = found
    return out


IMPORTS = _imports()


def _within(mod: str, prefixes) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


def _offenders(importers, forbidden, allowed_importers=()) -> list[str]:
    return sorted(f"{m} imports {i}" for m, deps in IMPORTS.items()
                  if _within(m, importers) and not _within(m, allowed_importers)
                  for i in deps if _within(i, forbidden))


def test_the_scan_sees_the_imports():
    """The rule below is not vacuous: the scan finds the known edges."""
    assert "firmware_py.flight.guidance.los" in IMPORTS["firmware_py.flight.core"]
    assert "auv_common.mavframe" in IMPORTS["sitl.hil"]
    assert any(i.startswith("sitl.") for i in IMPORTS["firmware_py.design.models"])


def test_shared_code_depends_on_none_of_the_programs():
    assert _offenders(["auv_common"], ["firmware_py", "sitl", "gcs"]) == []


def test_flight_code_imports_neither_the_plant_nor_the_ground_station_nor_the_tools():
    assert _offenders(["firmware_py"], ["sitl", "gcs", *TOOLS], allowed_importers=TOOLS) == []


def test_hot_path_imports_no_link_hal_runtime_or_pymavlink():
    forbidden = ["pymavlink", "firmware_py.link", "firmware_py.hal", "firmware_py.runtime", "firmware_py.mission",
                 "serial", "socket"]
    assert _offenders(["firmware_py.flight"], forbidden) == []


def test_plant_does_not_import_the_autopilot_or_the_ground_station():
    assert _offenders(["sitl"], ["firmware_py", "gcs"], allowed_importers=TOOLS) == []


def test_ground_station_does_not_import_the_autopilot_or_the_tools():
    """Only the in-process campaign flight (``gcs.campaign``) runs the autopilot's and the plant's classes."""
    assert _offenders(["gcs"], ["firmware_py", "sitl"], allowed_importers=["gcs.campaign"]) == []
    assert _offenders(["gcs"], list(TOOLS)) == []


def _folder(mod: str) -> str:
    """The unit of the one-way rule: a top-level module or sub-folder (``firmware_py.runtime.main``, the
    process entry that wires everything, stands on its own above the runtime's clock and scheduler)."""
    parts = mod.split(".")
    if mod.startswith("firmware_py.runtime.main"):
        return "firmware_py.runtime.main"
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def test_folders_import_each_other_one_way():
    own = {m for m in IMPORTS}
    graph: dict[str, set[str]] = defaultdict(set)
    for m, deps in IMPORTS.items():
        for d in deps:
            target = max((o for o in own if d == o or d.startswith(o + ".")), key=len, default=None)
            if target is not None and _folder(target) != _folder(m) and target.split(".")[0] in PACKAGES:
                # a package __init__ (e.g. ``import firmware_py`` for the MAVLink environment) is no edge
                if target in PACKAGES:
                    continue
                graph[_folder(m)].add(_folder(target))
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(n, path):
        state[n] = 1
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                cycles.append(path[path.index(d):] + [d] if d in path else path + [d])
            elif d not in state:
                visit(d, path + [d])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    assert cycles == [], " ; ".join(" -> ".join(c) for c in cycles)


def test_no_loose_modules_at_the_flight_package_root():
    """firmware_py's root holds only its package files and the ``python -m firmware_py.bench_loop`` entry."""
    loose = sorted(p.name for p in (REPO / "firmware_py").glob("*.py"))
    assert loose == ["__init__.py", "__main__.py", "bench_loop.py"]
