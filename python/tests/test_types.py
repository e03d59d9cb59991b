"""The typing of the package: ``py.typed`` ships, and ``_tag_rs.pyi`` declares exactly what the compiled module
defines (every function, class, method and property, and nothing it lacks), so a type checker sees the real API.
mypy itself runs on examples/python in CI (`.ci/run`)."""

import ast
from importlib import resources

import tag_rs
from tag_rs import _tag_rs


def stub():
    tree = ast.parse(resources.files("tag_rs").joinpath("_tag_rs.pyi").read_text())
    top, classes = set(), {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            top.add(node.name)
        elif isinstance(node, ast.ClassDef):
            top.add(node.name)
            classes[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
    return top, classes


def test_py_typed_ships():
    assert resources.files("tag_rs").joinpath("py.typed").is_file()


def test_the_stub_declares_what_the_module_defines():
    top, classes = stub()
    defined = {n for n in dir(_tag_rs) if not (n.startswith("__") and n != "__version__")}
    assert top == defined, f"in the module only: {defined - top}; in the stub only: {top - defined}"
    for name, declared in classes.items():
        cls = getattr(_tag_rs, name)
        own = {n for n in dir(cls) if not n.startswith("__")} | ({"__reduce__"} & set(vars(cls)))
        if "__new__" in vars(cls):  # a PyO3 constructor (#[new]), which a stub declares as __init__
            own.add("__init__")
        assert declared == own, f"{name}: in the class only {own - declared}; in the stub only {declared - own}"
    assert tag_rs.GpTeacher is _tag_rs.GpTeacher
