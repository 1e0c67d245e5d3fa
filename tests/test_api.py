"""Meta-tests of the API convention (docs/conventions.md, section API).

They walk every public ``__all__`` of the package and check, for every public
function, class and method: a numpydoc entry for each parameter, no mutable
default, no ``**kwargs`` (so an unknown keyword is a ``TypeError``), ``fs`` and
every option keyword-only; and the layout: private implementation modules, each
with an explicit ``__all__`` that its package re-exports, none shadowed by a function,
no import cycle between the toolbox's modules, no constant defined in two modules.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import warnings

import numpy as np
import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import lqgdesign

#: the public stage packages and the public top-level modules
PACKAGES = ("analysis", "controllers", "disturbances", "identify", "report", "telemetry", "tune")
MODULES = ("actuator", "cli", "demo", "errors", "loop", "models", "probes", "riccati", "scenarios")

#: the only parameters with a default that stay positional (the record constructors, frozen
#: dataclasses, take their fields in order and are not checked): ``noise_var`` where a
#: noise-free default makes sense (``simulate`` may take a ``noise=`` series instead; a
#: model's own innovation form), ``S`` one of the matrices of the Riccati equation, ``case``
#: the scenario, ``argv`` the command line
POSITIONAL_DEFAULTS = {
    ("noise_var", "lqgdesign.simulate"),
    ("noise_var", "lqgdesign.DisturbanceModel.innovation_form"),
    ("S", "lqgdesign.riccati.solve_filter_riccati"),
    ("case", "lqgdesign.scenarios.micado"),
    ("night", "lqgdesign.scenarios.micado_night"),
    ("argv", "lqgdesign.cli.main"),
}


def _public_modules():
    mods = [lqgdesign] + [importlib.import_module(f"lqgdesign.{p}") for p in PACKAGES]
    return mods + [importlib.import_module(f"lqgdesign.{m}") for m in MODULES]


def _public_objects():
    """(qualified name, object) of every public function and class, each once."""
    seen, out = set(), []
    for mod in _public_modules():
        for name in mod.__all__:
            obj = getattr(mod, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and id(obj) not in seen:
                seen.add(id(obj))
                out.append((f"{mod.__name__}.{name}", obj))
    return out


def _callables():
    """(name, callable, kind) for every public function, class constructor and method."""
    out = []
    for qual, obj in _public_objects():
        if inspect.isfunction(obj):
            out.append((qual, obj, "function"))
            continue
        if issubclass(obj, BaseException):       # exceptions and warnings take a message
            continue
        out.append((qual, obj, "class"))
        for name, attr in vars(obj).items():
            if name.startswith("_"):
                continue
            if isinstance(attr, property):
                out.append((f"{qual}.{name}", attr.fget, "property"))
            elif isinstance(attr, (classmethod, staticmethod)):
                out.append((f"{qual}.{name}", getattr(obj, name), "method"))
            elif inspect.isfunction(attr):
                out.append((f"{qual}.{name}", attr, "method"))
    return out


CALLABLES = _callables()
IDS = [c[0] for c in CALLABLES]
#: what takes arguments (properties do not)
ARGUMENTED = [c for c in CALLABLES if c[2] != "property"]
ARG_IDS = [c[0] for c in ARGUMENTED]


def _parameters(obj, kind):
    if kind == "class":
        if dataclasses.is_dataclass(obj):
            return [f.name for f in dataclasses.fields(obj) if f.init], None
        if issubclass(obj, tuple) and hasattr(obj, "_fields"):      # NamedTuple
            return list(obj._fields), None
        sig = inspect.signature(obj)
    else:
        sig = inspect.signature(obj)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    return [p.name for p in params], sig


def _documented(obj, kind) -> set[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")           # numpydoc warns on sections it does not know
        # without show_class_members, numpydoc would count every member as documented
        doc = (ClassDoc(obj, config={"show_class_members": False}) if kind == "class"
               else FunctionDoc(obj))
    sections = ["Parameters", "Other Parameters"] + (["Attributes"] if kind == "class" else [])
    names = set()
    for section in sections:
        for entry in doc[section]:
            names.update(n.strip().lstrip("*") for n in entry.name.split(","))
    return names


@pytest.mark.parametrize(("name", "obj", "kind"), CALLABLES, ids=IDS)
def test_every_parameter_has_a_numpydoc_entry(name, obj, kind):
    assert inspect.getdoc(obj), f"{name} has no docstring"
    if kind == "property":
        return
    params, _ = _parameters(obj, kind)
    documented = _documented(obj, kind)
    missing = [p for p in params if p not in documented]
    assert not missing, f"{name}: undocumented parameter(s) {missing}"
    if kind != "class":          # a class's Attributes may name more than its fields
        stale = sorted(documented - set(params))
        assert not stale, f"{name}: documented parameter(s) it does not take {stale}"


@pytest.mark.parametrize(("name", "obj", "kind"), ARGUMENTED, ids=ARG_IDS)
def test_no_mutable_default(name, obj, kind):
    if kind == "class" and dataclasses.is_dataclass(obj):
        defaults = {f.name: f.default for f in dataclasses.fields(obj)}
    else:
        sig = inspect.signature(obj)
        defaults = {p.name: p.default for p in sig.parameters.values()}
    bad = {k: d for k, d in defaults.items()
           if isinstance(d, (list, dict, set, bytearray, np.ndarray))}
    assert not bad, f"{name}: mutable default(s) {bad}"


@pytest.mark.parametrize(("name", "obj", "kind"), ARGUMENTED, ids=ARG_IDS)
def test_no_var_keyword_so_an_unknown_keyword_is_a_type_error(name, obj, kind):
    # Python itself refuses an unknown keyword unless the signature has **kwargs
    sig = inspect.signature(obj)
    assert not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()), \
        f"{name} takes **kwargs: an unknown keyword would not be refused"


FUNCTIONS = [c for c in ARGUMENTED if c[2] != "class"]


@pytest.mark.parametrize(("name", "obj", "kind"), FUNCTIONS, ids=[c[0] for c in FUNCTIONS])
def test_fs_and_options_are_keyword_only(name, obj, kind):
    sig = inspect.signature(obj)
    for p in sig.parameters.values():
        if p.name in ("self", "cls") or p.kind is not p.POSITIONAL_OR_KEYWORD:
            continue
        assert p.name != "fs", f"{name}: fs must be keyword-only"
        if p.default is not p.empty:
            assert (p.name, name) in POSITIONAL_DEFAULTS, \
                f"{name}: option {p.name!r} has a default and must be keyword-only"


def test_calls_with_an_unknown_keyword_raise_type_error():
    # the signature checks above, confirmed on real calls with otherwise valid arguments
    fs = 500.0
    loop = lqgdesign.Loop(fs)
    model = lqgdesign.DisturbanceModel.vibration(20.0, 0.05, 3.0, fs=fs)
    pol = model.simulate(4000, seed=0)[:, 0] + np.random.default_rng(1).standard_normal(4000)
    calls = [
        ("og", lambda: lqgdesign.lqg(model, loop, 1.0, og=2.0)),
        ("gian", lambda: lqgdesign.integrator(0.3, fs=fs, gian=0.2)),
        ("return_info", lambda: lqgdesign.identify.subspace(pol, 4, fs=fs, return_info=True)),
        ("disturbance", lambda: lqgdesign.simulate(lqgdesign.integrator(0.3, fs=fs), pol, loop,
                                                   disturbance=pol)),
        ("validation_fraction", lambda: lqgdesign.design(pol, fs=fs, validation_fraction=0.3)),
        ("no_such", lambda: lqgdesign.identify.select_order(pol, [2], fs=fs,
                                                           options={"no_such": 1})),
    ]
    for keyword, call in calls:
        with pytest.raises(TypeError, match=keyword):
            call()


def test_public_modules_declare_all_and_export_what_exists():
    for mod in _public_modules():
        assert isinstance(mod.__all__, list), mod.__name__
        assert sorted(set(mod.__all__)) == sorted(mod.__all__), f"{mod.__name__}: duplicates"
        for name in mod.__all__:
            assert hasattr(mod, name), f"{mod.__name__}.__all__ names missing {name!r}"


def test_implementation_modules_are_private_with_all_matching_the_package():
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(f"lqgdesign.{pkg_name}")
        leaf_names = set()
        for info in pkgutil.iter_modules(pkg.__path__):
            assert info.name.startswith("_"), \
                f"lqgdesign.{pkg_name}.{info.name}: implementation modules are private"
            leaf = importlib.import_module(f"lqgdesign.{pkg_name}.{info.name}")
            assert hasattr(leaf, "__all__"), f"{leaf.__name__} has no __all__"
            for name in leaf.__all__:
                assert hasattr(leaf, name), f"{leaf.__name__}.__all__ names missing {name!r}"
            leaf_names.update(leaf.__all__)
        # the package re-exports exactly what its leaf modules declare public
        assert sorted(leaf_names) == sorted(pkg.__all__), pkg_name


def test_no_module_is_shadowed_by_a_function():
    for mod in [lqgdesign] + [importlib.import_module(f"lqgdesign.{p}") for p in PACKAGES]:
        for info in pkgutil.iter_modules(mod.__path__):
            attr = getattr(mod, info.name, None)
            assert attr is None or inspect.ismodule(attr), \
                f"{mod.__name__}.{info.name} is both a module and a {type(attr).__name__}"
    # the case that prompted the rule
    assert inspect.isfunction(importlib.import_module("lqgdesign.identify").refine)
    assert importlib.util.find_spec("lqgdesign.identify._refine") is not None


def _import_graph():
    """Module -> set of lqgdesign modules it imports anywhere (relative imports resolved)."""
    import ast
    from pathlib import Path

    root = Path(lqgdesign.__file__).parent
    graph = {}
    for path in root.rglob("*.py"):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        name = ".".join(parts[:-1] if is_pkg else parts)
        package = name if is_pkg else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):  # imports inside functions too
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                if node.module:
                    deps.add(target)
                else:                                        # from . import a, b
                    deps.update(f"{target}.{a.name}" for a in node.names)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("lqgdesign"):
                deps.add(node.module)
        graph[name] = deps
    return graph


def test_module_imports_have_no_cycle():
    graph = _import_graph()
    modules = set(graph)
    state, stack = {}, []

    def visit(mod):
        state[mod] = "open"
        stack.append(mod)
        for dep in sorted(graph.get(mod, ())):
            dep = dep if dep in modules else dep.rpartition(".")[0]   # a name, not a module
            if dep == mod or dep not in modules:
                continue
            if state.get(dep) == "open":
                cycle = stack[stack.index(dep):] + [dep]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[mod] = "done"

    for mod in sorted(modules):
        if mod not in state:
            visit(mod)


def test_no_constant_is_defined_twice():
    # one meaning per name: a module-level constant (UPPER_CASE, private or not) lives in
    # one module only, so two stages cannot give one name two values
    import ast
    from collections import defaultdict
    from pathlib import Path

    where = defaultdict(list)
    for path in Path(lqgdesign.__file__).parent.rglob("*.py"):
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else (
                [node.target] if isinstance(node, ast.AnnAssign) else [])
            for t in targets:
                if isinstance(t, ast.Name) and t.id.lstrip("_").isupper() and t.id != "__all__":
                    where[t.id].append(path.name)
    twice = {k: v for k, v in where.items() if len(v) > 1}
    assert not twice, f"constants defined in more than one module: {twice}"
