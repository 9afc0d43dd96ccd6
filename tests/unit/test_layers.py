"""The dependency rule of the house: the core (model, solvers, experiments and the control
law) imports nothing of the contract, the bags, the nodes or the tools; the contract
(eha_msgs_py) imports nothing of eha_sim or eha_controller; the nodes import no tool."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("eha_sim", "eha_controller", "eha_msgs_py")
# layer -> the module prefixes in it (the longest prefix decides)
LAYERS = {
    "model": ("eha_sim.model",),
    "law": ("eha_controller.pid", "eha_controller"),
    "solvers": ("eha_sim.solvers", "eha_sim"),  # eha_sim/__init__ exports model and solvers
    "experiments": ("eha_sim.experiments",),
    "contract": ("eha_msgs_py",),
    "bags": ("eha_sim.bags",),
    "nodes": ("eha_sim.nodes", "eha_controller.controller_node"),
    "tools": ("eha_sim.tools",),
}
CORE = {"model", "law", "solvers", "experiments"}
ALLOWED = {
    "model": {"model"},
    "law": {"model", "law"},
    "solvers": {"model", "solvers"},
    "experiments": CORE,
    "contract": {"contract"},
    "bags": CORE | {"contract", "bags"},
    "nodes": CORE | {"contract", "bags", "nodes"},
    "tools": set(LAYERS),
}


def layer_of(module: str) -> str | None:
    best = max(((p, layer) for layer, prefixes in LAYERS.items() for p in prefixes
                if module == p or module.startswith(p + ".")), default=None,
               key=lambda pl: len(pl[0]))
    return best[1] if best else None


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, text: str | None = None) -> set[str]:
    """Every module a file imports, at any depth of the file (relative imports resolved)."""
    tree = ast.parse(path.read_text() if text is None else text)
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + [base]).strip(".")
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return {m for m in out if m.split(".")[0] in PACKAGES}


def sources():
    return [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]


def test_every_module_has_a_layer():
    assert [module_name(p) for p in sources() if layer_of(module_name(p)) is None] == []


def test_dependencies_run_one_way():
    wrong = []
    for path in sources():
        mine = layer_of(module_name(path))
        for target in imports(path):
            theirs = layer_of(target)
            if theirs is not None and theirs not in ALLOWED[mine]:
                wrong.append(f"{module_name(path)} ({mine}) imports {target} ({theirs})")
    assert wrong == []


def test_the_rule_sees_wrong_imports():
    """The check itself: a contract module importing the core, a model module importing a
    node by a relative import inside a function."""
    contract = imports(ROOT / "eha_msgs_py" / "x.py", "from eha_sim.solvers import PlantState\n")
    assert {layer_of(t) for t in contract} == {"solvers"}
    model = imports(ROOT / "eha_sim" / "model" / "x.py", "def f():\n    from ..nodes import plant_node\n")
    assert "eha_sim.nodes.plant_node" in model and "nodes" not in ALLOWED["model"]
