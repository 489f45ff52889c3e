"""The package's layers import downwards only: no module of dnpr imports one that imports it.

Read from the source with ``ast`` (no import, no compile; well under a second). Every
``import dnpr...`` counts, also those inside functions: a deferred import is still a
dependency. A package's ``__init__`` importing its own submodules is an edge too, so a
circle through it (``viewer/__init__`` -> ``viewer.cli`` -> ``cli`` -> ``viewer``) is found;
``from pkg import sub`` of a submodule is an edge to the submodule alone.
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
UPPER = ("dnpr.shipping", "dnpr.training", "dnpr.cli", "dnpr.viewer")
"""Layers above planning: planning must not reach up into them."""


def _graph() -> dict[str, set[str]]:
    mods = {}
    for p in (ROOT / "dnpr").rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p

    def owner(name):  # the dnpr module a dotted name lives in
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph = {}
    for m, p in mods.items():
        deps = set()
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                subs = [f"{node.module}.{a.name}" for a in node.names]
                names = [s for s in subs if s in mods] or [node.module]
                if len(names) < len(subs):  # names from the module itself, too
                    names.append(node.module)
            deps |= {owner(n) for n in names if n.split(".")[0] == "dnpr"}
        graph[m] = {d for d in deps if d and d != m and d != "dnpr"}
    return graph


def _cycles(graph):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles_between_dnpr_modules():
    assert _cycles(_graph()) == []


def test_planning_does_not_import_the_layers_above_it():
    graph = _graph()
    up = {m: sorted(d for d in deps if d.startswith(UPPER))
          for m, deps in graph.items() if m.startswith("dnpr.planning")}
    assert {m: d for m, d in up.items() if d} == {}
    assert not {d for d in graph["dnpr.evalfile"] if d.startswith(("dnpr.planning", *UPPER))}


def test_a_cycle_through_a_package_init_is_found():
    """The circle the house once had: a package's __init__ imports its command module,
    which imports the command line, which imports the package."""
    graph = {"dnpr.viewer": {"dnpr.viewer.cli"}, "dnpr.viewer.cli": {"dnpr.cli"},
             "dnpr.cli": {"dnpr.viewer"}}
    assert _cycles(graph) == [["dnpr.cli", "dnpr.viewer", "dnpr.viewer.cli"]]


def test_every_command_line_lives_in_the_cli_package():
    """``def main`` only under dnpr/cli/: the library modules keep no command line."""
    found = [str(p.relative_to(ROOT)) for p in (ROOT / "dnpr").rglob("*.py")
             if "def main(" in p.read_text() and "cli" not in p.relative_to(ROOT).parts]
    assert found == []


def test_no_private_name_is_imported_from_another_module():
    """What one module of dnpr (or a script, a benchmark) takes from another is public: no
    ``from dnpr.x import _name`` outside x itself (a package's ``__init__`` handing a name
    on counts too). Tests may reach into privates."""
    found = []
    for folder in ("dnpr", "scripts", "benchmarks"):
        for p in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(p.read_text())):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dnpr"):
                    found += [f"{p.relative_to(ROOT)}: {node.module}.{a.name}" for a in node.names
                              if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, found


def test_only_the_command_line_defers_imports_of_dnpr():
    """A module's dependencies on the package are read at its top. The command line alone
    imports the rest of dnpr inside its functions, so that each command loads only what it
    runs (`dnpr plan` neither the trainer and orbax nor sysid; `import dnpr` itself brings
    JAX and MJX, 1.2-2.7 s on a 2-core CPU, for every command)."""
    deferred = {}
    for p in (ROOT / "dnpr").rglob("*.py"):
        tree = ast.parse(p.read_text(), str(p))
        top = {id(x) for x in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top:
                mod = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                if mod and mod.split(".")[0] == "dnpr":
                    deferred.setdefault(str(p.relative_to(ROOT)), []).append(node.lineno)
    outside = {f: lines for f, lines in deferred.items() if not f.startswith("dnpr/cli/")}
    assert not outside, f"imports of dnpr inside functions outside dnpr/cli: {outside}"
