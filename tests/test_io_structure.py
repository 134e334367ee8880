"""drake_collab.io has no import cycle (not even inside functions) and one way to write files."""

from __future__ import annotations

import ast
from pathlib import Path

import drake_collab.io

IO = Path(drake_collab.io.__file__).parent


def _imported_io_modules(path: Path) -> set[str]:
    """The drake_collab.io submodules a file imports, wherever the import statement is."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[:2] == ["drake_collab", "io"] and len(parts) > 2:
                if (IO / f"{parts[2]}.py").is_file():
                    found.add(parts[2])
    return found


def test_no_import_cycles_in_io():
    graph = {p.stem: _imported_io_modules(p) for p in IO.glob("*.py") if p.stem != "__init__"}
    assert "_common" in graph and "formats" in graph
    assert graph["_common"] == set()  # the shared helpers import no other io module

    def reaches(start: str, target: str, seen: set[str]) -> bool:
        for nxt in graph.get(start, ()):
            if nxt == target or (nxt not in seen and reaches(nxt, target, seen | {nxt})):
                return True
        return False

    cycles = [m for m in graph if reaches(m, m, {m})]
    assert cycles == [], f"import cycles through {cycles}: {graph}"
    # Only the dispatcher (and the package) import the format modules.
    importers = {m for m, deps in graph.items() if deps & {"motive", "c3d", "tabular", "bvh"}}
    assert importers == {"formats"}


def test_files_are_written_only_through_the_shared_helpers():
    for path in IO.glob("*.py"):
        if path.stem == "_common":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name | ast.Attribute):
                name = node.func.id if isinstance(node.func, ast.Name) else node.func.attr
                method = isinstance(node.func, ast.Attribute)  # e.g. Path.write_text, np.savez
                writers = ("savez", "savez_compressed") + (
                    ("write_text", "write_bytes") if method else ()
                )
                assert name not in writers, f"{path.name}:{node.lineno} writes a file itself"
                if name == "open":
                    modes = [a.value for a in node.args[1:2] if isinstance(a, ast.Constant)]
                    modes += [k.value.value for k in node.keywords if k.arg == "mode"]
                    assert not any("w" in str(m) or "a" in str(m) for m in modes), (
                        f"{path.name}:{node.lineno} opens a file for writing"
                    )
