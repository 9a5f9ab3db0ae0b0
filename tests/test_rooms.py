"""The rooms' doors (docs/architecture.md): the pure numerics import only numerics and the
modules under every room; the orchestration imports no adapter; nothing below imports
upward.  Every ``import`` statement of the package is read (module level and inside
functions).  The one door allowed upward: a result object's ``plot()`` method importing
``imrac.plotting`` when called (python-control's ``TimeResponseData.plot`` style)."""

from __future__ import annotations

import ast
from pathlib import Path

import imrac

ROOT = Path(imrac.__file__).resolve().parent
NUMERICS = {"plants", "sim", "control", "adaptive", "tuning", "metrics", "stability",
            "trajectories", "identify"}  # fmt: skip
ORCHESTRATION = {"experiments"}
UNDER_EVERY_ROOM = {"errors", "defaults", "_checks", "papers", "_jitcache", "_numba", "_choices"}


def _room(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "package"  # ``from imrac import __version__``
    top = parts[1]
    if top in NUMERICS:
        return "numerics"
    if top in ORCHESTRATION:
        return "orchestration"
    if top in UNDER_EVERY_ROOM:
        return "under"
    return f"adapter {top}"


ALLOWED = {
    "numerics": {"numerics", "under"},
    "orchestration": {"numerics", "orchestration", "under", "package"},
    "under": {"under"},
}


def _imports(path: Path, package: str) -> list[tuple[str, int, str | None]]:
    """(imported module, line, enclosing function name or None) of every import in ``path``."""
    out: list[tuple[str, int, str | None]] = []

    def visit(node: ast.AST, func: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else func
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                out.append((target, child.lineno, func))
            elif isinstance(child, ast.Import):
                out.extend((a.name, child.lineno, func) for a in child.names)
            visit(child, name)

    visit(ast.parse(path.read_text(encoding="utf-8")), None)
    return [x for x in out if x[0] == "imrac" or x[0].startswith("imrac.")]


def _modules() -> list[tuple[Path, str, str]]:
    """(file, module, package it is in) of every module of imrac."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("").parts
        module = ".".join(("imrac", *rel)).removesuffix(".__init__")
        out.append((path, module, module if path.name == "__init__.py" else
                    module.rsplit(".", 1)[0]))  # fmt: skip
    return out


def test_no_room_imports_upward() -> None:
    checked, wrong = 0, []
    for path, module, package in _modules():
        room = _room(module)
        if room not in ALLOWED:
            continue  # adapters may import any room below them
        for target, line, func in _imports(path, package):
            checked += 1
            to = _room(target)
            if to in ALLOWED[room]:
                continue
            if func == "plot" and target == "imrac.plotting":
                continue  # the result objects' lazy plot(): the one door upward
            wrong.append(f"{module}:{line} ({room}) imports {target} ({to})")
    assert checked > 100  # the walk found the package's imports
    assert wrong == [], "\n".join(wrong)


def test_the_checker_sees_an_upward_import(tmp_path: Path) -> None:
    # The same reading of a module that imports the store from inside a function.
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from ..store import engine_for\n    return engine_for\n")
    found = _imports(bad, "imrac.plants")
    assert found == [("imrac.store", 2, "f")] and _room(found[0][0]) == "adapter store"


def test_a_result_plots_itself_through_plotting() -> None:
    from imrac.control import PD
    from imrac.sim import step_response

    resp = step_response("amiri2023:hip", PD(10.0, 0.1), t_end=1.0)
    fig = resp.plot("hip")
    try:
        (ax,) = [a for a in fig.axes if a.get_visible()]
        assert ax.get_title() == "hip"
        line = ax.get_lines()[0]
        assert len(line.get_xdata()) == len(resp.time)
    finally:
        from imrac.plotting import close_figure

        close_figure(fig)


def test_adapters_use_the_other_packages_public_faces() -> None:
    checked, wrong = 0, []
    for path, module, package in _modules():
        room = _room(module)
        if not room.startswith("adapter"):
            continue
        for target, line, _func in _imports(path, package):
            parts = target.split(".")
            if len(parts) < 2 or parts[1] == module.split(".")[1]:
                continue  # the package itself, or its own modules
            checked += 1
            if any(p.startswith("_") for p in parts[2:]):
                wrong.append(f"{module}:{line} imports {target}")
    assert checked > 100  # every adapter's imports of the other packages
    assert wrong == [], "\n".join(wrong)


def test_no_command_module_imports_another() -> None:
    """``imrac.cli``: each command module imports ``_common`` and nothing else of the CLI
    (``_main`` builds the parser from them all)."""
    cli = ROOT / "cli"
    commands = [p for p in sorted(cli.glob("_*.py"))
                if not p.stem.startswith("__") and p.stem not in ("_common", "_main")]  # fmt: skip
    assert len(commands) >= 7
    wrong = []
    for path in commands:
        for target, line, _func in _imports(path, "imrac.cli"):
            if target.startswith("imrac.cli") and target not in ("imrac.cli._common",):
                wrong.append(f"imrac.cli.{path.stem}:{line} imports {target}")
    assert wrong == [], "\n".join(wrong)
