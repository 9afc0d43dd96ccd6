"""The dependency rule of the house: the core (model, solvers, experiments and the control
law) imports nothing of the contract, the bags, the nodes or the tools, and nothing of ROS; the
contract (eha_msgs_py) imports nothing of eha_sim but its errors, nor of eha_controller; the
nodes import no tool; the errors module imports nothing of the project."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("eha_sim", "eha_controller", "eha_msgs_py")
# layer -> the module prefixes in it (the longest prefix decides)
LAYERS = {
    "errors": ("eha_sim.errors",),
    "model": ("eha_sim.model", "eha_sim.lazy"),
    "law": ("eha_controller.pid", "eha_controller.timeline", "eha_controller.shaping"),
    "solvers": ("eha_sim.solvers",),
    "experiments": ("eha_sim.experiments",),
    "contract": ("eha_msgs_py",),
    "bags": ("eha_sim.bags",),
    "nodes": ("eha_sim.nodes", "eha_controller.controller_node"),
    "tools": ("eha_sim.tools",),
}
# the packages' own __init__: what they export decides their layer
INITS = {"eha_sim": "solvers", "eha_controller": "law"}
CORE = {"errors", "model", "law", "solvers", "experiments"}
# what the core may not import from outside: ROS, its messages, bag files
NOT_IN_CORE = ("rclpy", "rosbags", "rcl_interfaces", "builtin_interfaces", "rosidl", "mcap")
ALLOWED = {layer: {"errors"} | allowed for layer, allowed in {
    "errors": set(),
    "model": {"model"},
    "law": {"model", "law"},
    "solvers": {"model", "solvers"},
    "experiments": CORE,
    "contract": {"contract"},
    "bags": CORE | {"contract", "bags"},
    "nodes": CORE | {"contract", "bags", "nodes"},
    "tools": set(LAYERS),
}.items()}


def layer_of(module: str) -> str | None:
    if module in INITS:
        return INITS[module]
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
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "exports":
            out |= {k.value for k in node.args[1].keys}  # a package's lazy exports (lazy.py)
    return out


def ours(modules: set[str]) -> set[str]:
    return {m for m in modules if m.split(".")[0] in PACKAGES}


def sources():
    return [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]


def test_every_module_has_a_layer():
    assert [module_name(p) for p in sources() if layer_of(module_name(p)) is None] == []


def test_dependencies_run_one_way():
    wrong = []
    for path in sources():
        mine = layer_of(module_name(path))
        for target in ours(imports(path)):
            theirs = layer_of(target)
            if theirs is not None and theirs not in ALLOWED[mine]:
                wrong.append(f"{module_name(path)} ({mine}) imports {target} ({theirs})")
    assert wrong == []


def test_the_core_imports_nothing_of_ros():
    wrong = [f"{module_name(p)} imports {m}" for p in sources() if layer_of(module_name(p)) in CORE
             for m in imports(p) if m.split(".")[0] in NOT_IN_CORE or m.split(".")[0].endswith("_msgs")]
    assert wrong == []


def test_the_rule_sees_wrong_imports():
    """The check itself: a contract module importing the core, a model module importing a
    node by a relative import inside a function."""
    contract = ours(imports(ROOT / "eha_msgs_py" / "x.py", "from eha_sim.solvers import PlantState\n"))
    assert {layer_of(t) for t in contract} == {"solvers"}
    assert layer_of("eha_sim.newmodule") is None  # a module outside every room has no layer
    model = imports(ROOT / "eha_sim" / "model" / "x.py", "def f():\n    from ..nodes import plant_node\n")
    assert "eha_sim.nodes.plant_node" in model and "nodes" not in ALLOWED["model"]
    lazy = imports(ROOT / "eha_sim" / "model" / "__init__.py",
                   'exports(__name__, {"eha_sim.tools.cli": ("main",)})\n')
    assert layer_of(next(iter(ours(lazy)))) == "tools"  # a lazy export is an import too


def test_a_lazy_package_lists_its_exports_without_loading_them():
    """dir() shows a package's lazy exports (as completion in a shell reads them) and loads
    none of their modules: numba stays out until a name is used."""
    code = ("import sys, eha_sim; d = dir(eha_sim); print('load_params' in d, 'EhaPlant' in d, "
            "'numba' in sys.modules, eha_sim.load_params.__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True", "False", "eha_sim.model.params"]


def test_bad_input_is_raised_as_an_eha_error_of_the_errors_module():
    """One errors module: the exception classes of bad input are defined in eha_sim/errors.py
    only, each an EhaError (what the shells catch), and the project raises no bare ValueError,
    TypeError or KeyError of its own (a shell would take it for a bug; tracebacks are for
    those). StudyInterrupted (tools/study.py) is a Ctrl-C carried out of a study, not input."""
    import eha_sim.errors as errors

    defined, raised = [], []
    for path in sources():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                    getattr(b, "id", "").endswith(("Error", "Exception")) for b in node.bases):
                defined.append(f"{module_name(path)}.{node.name}")
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and getattr(
                    node.exc.func, "id", "") in ("ValueError", "TypeError", "KeyError"):
                raised.append(f"{module_name(path)}:{node.lineno}")
    mine = {f"eha_sim.errors.{c.__name__}" for c in vars(errors).values()
            if isinstance(c, type) and issubclass(c, errors.EhaError)}
    assert sorted(set(defined) - mine) == ["eha_sim.tools.study.StudyInterrupted"]
    assert len(mine) >= 14 and raised == []
