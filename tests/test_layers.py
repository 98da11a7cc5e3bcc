"""The package's layers (docs/index.md): every import goes down, no module imports itself back through others,
and only the commands (cli/) know the terminal.

Imports inside functions count too: a lazy import is still an arrow. The layers, top first, are
:data:`LAYERS`; a unit is a package under av4ev_cli/ or a top-level module.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "av4ev_cli"

LAYERS: list[tuple[str, ...]] = [  # top first; a unit imports only units of layers below its own
    ("__main__",),
    ("cli",),  # typer + rich, one thin module per command
    ("campaign",),  # batches of headless simulated drives (av4ev campaign), local or on Dask
    ("session",),  # building a run without the terminal
    ("preflight", "emulate"),
    ("sim", "analysis"),  # the simulated kart: a drive backend; lap analysis of runs (av4ev laps)
    ("drive",),  # the pipeline: samples, the Backend protocol, stages, the loop, the kart and replay backends
    ("links",),  # the device layer: one reader per wire, the wire protocols
    ("gnss", "perception", "raceline", "resources"),
    ("track_io", "track_import", "plotting"),
    ("track", "plant"),
    ("track_schema", "vehicle"),
    ("schema", "polyline", "log"),
    ("geo", "config"),
    ("parse", "files", "netaddr", "serial_port", "interrupts"),
    ("errors", "jsonsafe", "__init__"),
]
TERMINAL = ("typer", "rich", "click")


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module ``path`` imports, at any depth (``from pkg import sub`` is ``pkg.sub`` when that is a module)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f"{node.module}.{a.name}" for a in node.names} & modules.keys()
            out.update(subs or {node.module})
            if len(subs) < len(node.names):
                out.add(node.module)
    return out


def _unit(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {t for t in _imports(p, mods) if t in mods and t != m} for m, p in mods.items()}


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in _modules()}
    placed = {u for layer in LAYERS for u in layer}
    assert units <= placed, f"add to LAYERS: {sorted(units - placed)}"


def test_every_import_goes_down_a_layer():
    rank = {u: i for i, layer in enumerate(LAYERS) for u in layer}
    up = sorted(f"{m} -> {t}" for m, targets in _graph().items() for t in targets
                if _unit(m) != _unit(t) and rank[_unit(t)] <= rank[_unit(m)])
    assert up == []


def test_no_module_imports_itself_back():
    graph = _graph()
    state: dict[str, int] = defaultdict(int)  # 0 new, 1 on the path, 2 done
    cycles: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph[m]):
            if state[t] == 1:
                cycles.append([*path[path.index(t):], t])
            elif state[t] == 0:
                visit(t, [*path, t])
        state[m] = 2

    for m in sorted(graph):
        if state[m] == 0:
            visit(m, [m])
    assert cycles == []


def test_only_the_commands_know_the_terminal():
    mods = _modules()
    knows = sorted(m for m, p in mods.items() if _unit(m) not in ("cli", "__main__")
                   and any(t.split(".")[0] in TERMINAL for t in _imports(p, mods)))
    assert knows == []
