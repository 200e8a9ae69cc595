"""The layers of the README, checked over the source: imports point down only, and no cycles.

Layers, bottom up: core (``gaitsim`` and its top-level modules), generators (``gaitsim.gaits``),
``replay`` (online physics), app (``gaitsim.app``, ``gaitsim.envs``, ``gaitsim.__main__``).
Core imports only core; generators import core and generators; ``replay`` imports core and
``replay`` (never a generator); the app may import everything. Every import counts, also one
inside a function. A module's import of one of its own parent packages is not an edge (Python
has initialised the parent before the child).
"""

from __future__ import annotations

import ast
import io
import tokenize
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("gaitsim", "replay")
APP = ("gaitsim.app", "gaitsim.envs", "gaitsim.__main__")
ALLOWED = {
    "core": {"core"},
    "generators": {"core", "generators"},
    "replay": {"core", "replay"},
    "app": {"core", "generators", "replay", "app"},
}
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120
REASON = "Size:"  # a module or function over the limit says why, in its docstring, after this


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def layer(module: str) -> str:
    """The layer of a module of gaitsim or replay."""
    if module == "replay" or module.startswith("replay."):
        return "replay"
    if any(module == a or module.startswith(a + ".") for a in APP):
        return "app"
    if module == "gaitsim.gaits" or module.startswith("gaitsim.gaits."):
        return "generators"
    return "core"


def _resolve(name: str) -> str | None:
    """The module of ours that an imported dotted name refers to (longest known prefix)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in MODULES:
            return candidate
    return None


def imports_of(module: str) -> set[str]:
    """Every module of ours that ``module`` imports, at any depth of its code."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for name in names:
            target = _resolve(name)
            if target is not None and target != module:
                found.add(target)
    ancestors = {".".join(module.split(".")[:n]) for n in range(1, module.count(".") + 1)}
    return found - ancestors


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_has_a_layer_and_the_layers_exist():
    layers = {layer(m) for m in MODULES}
    assert layers == {"core", "generators", "replay", "app"}
    assert layer("gaitsim.impulsive") == "core"  # the reset's double support lives in the core
    assert layer("gaitsim.app.cli") == "app"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down_only(module):
    own = layer(module)
    bad = sorted(t for t in GRAPH[module] if layer(t) not in ALLOWED[own])
    assert not bad, f"{module} ({own}) imports {[(b, layer(b)) for b in bad]}"


def test_no_import_cycle():
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                cycle = stack[stack.index(t) :] + [t]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_the_checker_sees_violations(tmp_path):
    """The rules above can fail: a synthetic core module importing the app is caught."""
    assert "gaitsim.app.cli" not in ALLOWED["core"]
    src = "def f():\n    from gaitsim.app import sweep\n    import replay.sim\n"
    tree = ast.parse(src)
    seen = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            seen |= {_resolve(f"{node.module}.{a.name}") for a in node.names}
        elif isinstance(node, ast.Import):
            seen |= {_resolve(a.name) for a in node.names}
    assert {layer(s) for s in seen} == {"app", "replay"}
    assert not ({layer(s) for s in seen} <= ALLOWED["core"])


def _code_lines(text: str) -> int:
    """Lines holding code (not blank, not only a comment)."""
    lines = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type not in (
            tokenize.COMMENT,
            tokenize.NL,
            tokenize.NEWLINE,
            tokenize.INDENT,
            tokenize.DEDENT,
            tokenize.ENDMARKER,
        ):
            lines.update(range(tok.start[0], tok.end[0] + 1))
    return len(lines)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_size_limits_or_a_written_reason(module):
    text = MODULES[module].read_text()
    tree = ast.parse(text)
    doc = ast.get_docstring(tree) or ""
    n = len(text.splitlines())
    assert n <= MAX_MODULE_LINES or REASON in doc, (
        f"{module}: {n} lines > {MAX_MODULE_LINES} and no '{REASON}' reason in its docstring"
    )
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            fdoc = ast.get_docstring(node) or ""
            assert length <= MAX_FUNCTION_LINES or REASON in fdoc, (
                f"{module}.{node.name}: {length} lines > {MAX_FUNCTION_LINES} and no"
                f" '{REASON}' reason in its docstring"
            )
