#!/usr/bin/env python3
"""Draw lavlink's import graph and check it: no circles, and every import runs down the layers.

Each module of ``lavlink/`` (and of ``sim/``, installed as ``lavlink_sim``) is a node; each import
found in it, at any depth (inside functions and ``TYPE_CHECKING`` blocks too: a type-only import is
still a dependency a reader has to follow), is an arrow. The layers, from the bottom:

    foundations < mavlink < planning < mission < bridge < operator < replay and bench < cli

A module may import its own layer and the layers below it. ``sim/`` stands in for the vehicle: it
may use the foundations, the MAVLink layer and missions, never the bridge or anything above.

    python tools/import_graph.py            # the layers, the arrows between them, what is wrong
    python tools/import_graph.py --dot FILE # the module graph as Graphviz DOT, one cluster a layer

``tests/test_layers.py`` runs :func:`check` and fails on any circle or upward import.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: (layer name, the module prefixes it holds), bottom first
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundations", ("lavlink.foundations",)),
    ("mavlink", ("lavlink.mavlink",)),
    ("planning", ("lavlink.plan",)),
    ("mission", ("lavlink.mission",)),
    ("bridge", ("lavlink.bridge",)),
    ("operator", ("lavlink.operator",)),
    ("replay and bench", ("lavlink.replay", "lavlink.bench", "lavlink.demo", "lavlink.testing")),
    ("cli", ("lavlink.cli", "lavlink.__main__")),
)
#: the package's own __init__ holds the version only: it sits below everything
BOTTOM = ("lavlink",)
#: what the SITL vehicle may import
SIM_MAY_USE = ("foundations", "mavlink", "mission")
#: generated code, not ours to draw (mavgen's output imports pymavlink only)
SKIP = ("lavlink.mavlink.dialects.lavlink_v20",)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "sim":
        parts[0] = "lavlink_sim"
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    found = {}
    for top in ("lavlink", "sim"):
        for path in sorted((ROOT / top).rglob("*.py")):
            name = module_name(path)
            if name not in SKIP:
                found[name] = path
    return found


def imports_of(path: Path, name: str, known: set[str]) -> set[str]:
    """The lavlink modules ``path`` imports (``from pkg import sub`` counts as ``pkg.sub`` when
    ``sub`` is a module, else as ``pkg``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def graph() -> dict[str, set[str]]:
    found = modules()
    known = set(found)
    return {name: imports_of(path, name, known) for name, path in found.items()}


def layer_of(name: str) -> int | None:
    """The layer index of a lavlink module (-1: the package's own __init__; None: sim)."""
    if name in BOTTOM:
        return -1
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return i
    return None


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def upward(edges: dict[str, set[str]]) -> list[str]:
    """Every import from a lower layer to a higher one, and every import sim/ may not make."""
    names = [n for n, _ in LAYERS]
    allowed_for_sim = {names.index(n) for n in SIM_MAY_USE} | {-1}
    wrong = []
    for src, targets in sorted(edges.items()):
        for dst in sorted(targets):
            s, d = layer_of(src), layer_of(dst)
            if src.startswith("lavlink_sim"):
                if dst.startswith("lavlink_sim"):
                    continue
                if d not in allowed_for_sim:
                    wrong.append(f"{src} (sim) imports {dst} ({names[d] if d is not None and d >= 0 else '?'})")
                continue
            if s is None or d is None:
                if dst.startswith("lavlink_sim") and s is not None and s < names.index("replay and bench"):
                    wrong.append(f"{src} ({names[s]}) imports the SITL vehicle {dst}")
                continue
            if d > s:
                wrong.append(f"{src} ({names[s] if s >= 0 else 'lavlink'}) imports {dst} ({names[d]})")
    return wrong


def check() -> tuple[list[list[str]], list[str]]:
    edges = graph()
    return circles(edges), upward(edges)


def to_dot(edges: dict[str, set[str]]) -> str:
    lines = ["digraph lavlink {", "  rankdir=BT; node [shape=box, fontsize=10];"]
    by_layer: dict[str, list[str]] = defaultdict(list)
    for name in edges:
        i = layer_of(name)
        by_layer["sim" if i is None else ("lavlink" if i < 0 else LAYERS[i][0])].append(name)
    for k, (layer, members) in enumerate(sorted(by_layer.items())):
        lines.append(f'  subgraph cluster_{k} {{ label="{layer}";')
        lines += [f'    "{m}";' for m in sorted(members)]
        lines.append("  }")
    for src, targets in sorted(edges.items()):
        lines += [f'  "{src}" -> "{dst}";' for dst in sorted(targets)]
    lines.append("}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dot", type=Path, help="write the module graph as Graphviz DOT to this file")
    args = parser.parse_args(argv)
    edges = graph()
    if args.dot:
        args.dot.write_text(to_dot(edges))
    counts: dict[tuple[str, str], int] = defaultdict(int)
    for src, targets in edges.items():
        for dst in targets:
            s, d = layer_of(src), layer_of(dst)
            if s is not None and d is not None and s != d and s >= 0 and d >= 0:
                counts[(LAYERS[s][0], LAYERS[d][0])] += 1
    print(f"{len(edges)} modules, {sum(len(t) for t in edges.values())} imports between them")
    for (a, b), n in sorted(counts.items(), key=lambda kv: [x for x, _ in LAYERS].index(kv[0][0])):
        print(f"  {a:>16} -> {b:<16} {n}")
    found_circles, wrong = circles(edges), upward(edges)
    for c in found_circles:
        print("circle:", " -> ".join(c))
    for w in wrong:
        print("upward:", w)
    print(f"{len(found_circles)} circles, {len(wrong)} upward imports")
    return 1 if found_circles or wrong else 0


if __name__ == "__main__":
    sys.exit(main())
