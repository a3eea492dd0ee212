"""The allowed imports between granclog's layers, read from the source (lazy imports included).

- the engine imports nothing of the runner, the store, plot, the CLI or config;
  its kernel modules import nothing outside the engine (and the errors);
- the engine never imports granclog.measure: its measurements (the contact
  angles, the arch, the surface) are its own modules, so nothing below the
  engine depends on a layer above it;
- analysis never imports the engine, numba or matplotlib (the engine's numpy
  measurements, engine.configuration, it may);
- config imports only the engine's parameters and the numpy twins of its floor
  and edge tests (both numba-free), and the errors;
- plot is the only importer of matplotlib;
- no two modules import each other, directly or round a loop (a package's
  ``__init__`` and its own modules aside).
"""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "granclog"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every module an import statement of the file names, anywhere in it, resolved."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            out.add(target)
            # "from granclog import analysis": a module imported by name
            out.update(f"{target}.{a.name}" for a in node.names)
    return out


MODULES = {_module_name(p): imports_of(p) for p in sorted(PKG.rglob("*.py"))}


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _offenders(layer: str, forbidden, allow=()):
    bad = []
    for mod, imps in MODULES.items():
        if not _under(mod, layer):
            continue
        for imp in imps:
            if any(_under(imp, f) for f in forbidden) and not any(_under(imp, a) for a in allow):
                bad.append(f"{mod} imports {imp}")
    return sorted(bad)


def test_the_layers_are_found():
    for layer in ("granclog.engine.avalanche", "granclog.engine.params", "granclog.engine.contacts",
                  "granclog.runner.experiment", "granclog.analysis", "granclog.plot",
                  "granclog.config.schema", "granclog.store", "granclog.cli"):
        assert layer in MODULES
    # the parser sees relative and lazy imports: the engine core uses the kernels and
    # the measurements; the runner's frames, lazily inside a function, the arch
    assert "granclog.engine.avalanche" in MODULES["granclog.engine.core"]
    assert "granclog.engine.contacts" in MODULES["granclog.engine.core"]
    assert "granclog.engine.arch" in MODULES["granclog.runner.frames"]


def test_engine_imports_no_runner_store_plot_cli_or_config():
    assert _offenders("granclog.engine", ["granclog.runner", "granclog.store", "granclog.plot",
                                          "granclog.cli", "granclog.config", "granclog.analysis",
                                          "matplotlib", "h5py", "click"]) == []


def test_kernel_modules_import_only_the_engine():
    kernels = [m for m in MODULES if _under(m, "granclog.engine") and m not in
               ("granclog.engine", "granclog.engine.core")]
    bad = []
    for mod in kernels:
        for imp in MODULES[mod]:
            if _under(imp, "granclog") and not (_under(imp, "granclog.engine") or imp == "granclog.errors"
                                                or imp.startswith("granclog.errors.")):
                bad.append(f"{mod} imports {imp}")
    assert bad == []


def test_engine_never_imports_measure():
    """The engine never imports granclog.measure (which is gone: the engine's own
    measurement modules replaced it), so no cycle runs from the engine up and back."""
    assert _offenders("granclog.engine", ["granclog.measure"]) == []


def test_analysis_never_imports_the_engine():
    assert _offenders("granclog.analysis", ["granclog.engine", "granclog.measure", "granclog.runner",
                                            "granclog.plot", "granclog.cli", "numba", "matplotlib"],
                      allow=["granclog.engine.configuration"]) == []


def test_config_imports_only_the_engine_parameters():
    assert _offenders("granclog.config", ["granclog.engine", "granclog.measure", "granclog.runner",
                                          "granclog.store", "granclog.plot", "granclog.cli", "numba"],
                      allow=["granclog.engine.params", "granclog.engine.space_np"]) == []


@pytest.mark.parametrize("library", ["matplotlib"])
def test_only_plot_imports_matplotlib(library):
    bad = [f"{m} imports {i}" for m, imps in MODULES.items() if not _under(m, "granclog.plot")
           for i in imps if _under(i, library)]
    assert bad == []


def test_the_numpy_modules_of_the_engine_load_no_numba():
    """engine.configuration (which analysis imports), engine.space_np and engine.scene (the
    fixed grains, which engine.params and so the config check) load no numba."""
    import subprocess
    import sys

    code = ("import sys, granclog.engine.configuration, granclog.engine.space_np, granclog.engine.scene; "
            "assert 'numba' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return found


PACKAGES = {_module_name(p) for p in PKG.rglob("__init__.py")}


def _edges_between_modules(mod):
    """The granclog modules ``mod`` imports, leaving out a package and its own submodules
    (a package's ``__init__`` re-exports its modules, which may name the package)."""
    return {i for i in MODULES[mod] if i in MODULES and i != mod
            and not (i in PACKAGES and mod.startswith(i + ".")) and not (mod in PACKAGES and i.startswith(mod + "."))}


def test_no_import_cycles_between_modules():
    """No two modules import each other, directly or round a loop (lazy imports count)."""
    assert _cycles({m: _edges_between_modules(m) for m in MODULES}) == []


def test_a_planted_cycle_is_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
