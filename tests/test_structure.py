"""The package's layout rules: stage order, no import cycles, no private reach-ins, small modules."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "linkcad"

# the pipeline, lowest first: a module may import from its own layer or a lower one
LAYERS = ["errors", "machine", "rundir", "files", "presets", "surface", "graph", "linkage", "collision", "optimize",
          "deform", "kit", "runs", "api", "report", "editor", "bench", "cli"]


def modules():
    out = {}
    for f in sorted(PKG.rglob("*.py")):
        parts = list(f.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports(path, known):
    """(module imported, names, line) for every linkcad import, lazy ones included."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.split(".")[0] == "linkcad":
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                yield (sub if sub in known else node.module), a.name, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "linkcad":
                    yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level:
            yield "relative", None, node.lineno


def layer(mod):
    parts = mod.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS else -1


def graph():
    known = modules()
    return known, {m: [(i, n, ln) for i, n, ln in imports(f, known) if i != m]
                   for m, f in known.items()}


def test_absolute_imports_only():
    _, g = graph()
    rel = [(m, ln) for m, deps in g.items() for i, _, ln in deps if i == "relative"]
    assert not rel


def test_no_stage_imports_a_later_stage():
    _, g = graph()
    up = [(m, i, ln) for m, deps in g.items() if m.count(".") >= 1 and layer(m) >= 0
          for i, _, ln in deps if layer(i) > layer(m)]
    assert not up, "imports that point up the pipeline: " + ", ".join(f"{m}:{ln} -> {i}"
                                                                    for m, i, ln in up)


def test_no_import_cycles():
    known, g = graph()
    edges = {m: {i for i, _, _ in deps if i in known and not i.endswith("__init__")
                 and known[i].name != "__init__.py"} for m, deps in g.items()
             if known[m].name != "__init__.py"}
    state, cycle = {}, []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(edges.get(m, ())):
            if state.get(d) == 1:
                cycle.append(stack[stack.index(d):] + [d] if d in stack else [m, d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert not cycle, "import cycles: " + "; ".join(" -> ".join(c) for c in cycle)


def test_no_private_names_across_modules():
    _, g = graph()
    private = [(m, i, n) for m, deps in g.items() for i, n, _ in deps
               if n and n.startswith("_") and not n.startswith("__")]
    assert not private


@pytest.mark.parametrize("mod", sorted(modules()))
def test_module_is_small_and_documented(mod):
    f = modules()[mod]
    text = f.read_text()
    assert len(text.splitlines()) <= 500, f"{f} has {len(text.splitlines())} lines"
    if f.name != "__main__.py":
        assert ast.get_docstring(ast.parse(text)), f"{f} has no module docstring"


def test_no_asserts_in_the_package():
    """Validation raises: ``python -O`` strips asserts."""
    found = [(m, n.lineno) for m, f in modules().items()
             for n in ast.walk(ast.parse(f.read_text())) if isinstance(n, ast.Assert)]
    assert not found


def test_every_user_error_says_what_to_do():
    """The brief's one line is ``linkcad: error: ITEM: problem (fix: ...)``: every
    :class:`linkcad.errors.LinkcadError` the package raises is given its fix."""
    missing = []
    for m, f in modules().items():
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "LinkcadError":
                keys = {k.arg for k in n.keywords}
                if "fix" not in keys and None not in keys:  # (None: a **kwargs pass-on)
                    missing.append(f"{m}:{n.lineno}")
    assert not missing, f"LinkcadError without fix= at {missing}"
