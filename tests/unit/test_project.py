"""Project-level promises: the README's two commands, CI running exactly the README's test command,
and no run-time reads outside the package."""
from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [ln.strip() for ln in quick.splitlines() if ln.startswith("    ") and ln.strip()]


def test_readme_quick_start_has_exactly_two_commands():
    cmds = _readme_commands()
    assert len(cmds) == 2, cmds
    assert cmds[0].endswith("auv-sim"), cmds[0]
    assert "pytest" in cmds[1], cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1] in ci


def test_nothing_reads_the_shared_folder():
    pattern = re.compile(r"\.\./shared|/work/shared|shared/paper")
    offenders = []
    for pkg in ("firmware_py", "sitl", "gcs", "tests"):
        for path in (REPO / pkg).rglob("*.py"):
            if pattern.search(path.read_text(errors="replace")) and path.name != "test_project.py":
                offenders.append(str(path.relative_to(REPO)))
    assert offenders == []


def test_paper_reference_is_shipped_with_the_package():
    from sitl import paper

    ref = paper.load()
    assert ref["surge"]["tf_num"] == [0.0022]
    assert ref["waypoints"]["z"] == [10.0, 20.0, 10.0, 0.0]
    assert ref["thrusters"]["max_forward_thrust_N"] == 120.0


# import name -> distribution name, where they differ
_DIST = {"serial": "pyserial", "MAVProxy": "mavproxy", "yaml": "pyyaml", "dask": "distributed"}


def _declared() -> tuple[set[str], set[str]]:
    import tomllib

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    name = re.compile(r"^[A-Za-z0-9_.\-]+")
    core = {name.match(d).group(0).lower() for d in meta["dependencies"]}
    extra = {name.match(d).group(0).lower() for ds in meta.get("optional-dependencies", {}).values() for d in ds}
    return core, extra


def _third_party_imports(folders: tuple[str, ...]) -> dict[str, str]:
    import ast
    import sys

    own = {"firmware_py", "sitl", "gcs", "tests", "auv_common"}
    found: dict[str, str] = {}
    for pkg in folders:
        for path in (REPO / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    top = n.split(".")[0]
                    if top not in own and top not in sys.stdlib_module_names:
                        found.setdefault(top, str(path.relative_to(REPO)))
    return found


def test_every_imported_package_is_declared():
    """A fresh install must bring every package the code imports (scipy was once missing)."""
    core, extra = _declared()
    for top, where in _third_party_imports(("firmware_py", "sitl", "gcs")).items():
        dist = _DIST.get(top, top).lower()
        assert dist in core or dist in extra, f"{top} (imported by {where}) is not declared in pyproject.toml"
    for top, where in _third_party_imports(("tests",)).items():
        dist = _DIST.get(top, top).lower()
        assert dist in core or dist in extra, f"{top} (imported by {where}) is not declared in pyproject.toml"
