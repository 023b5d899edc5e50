"""The dependency direction of the README's layout: `diagrams` -> `perception`, `planning` -> `relaff_drake`,
and the core never imports Drake. Each check imports modules in a fresh interpreter, so what an
earlier test imported cannot hide (or fake) a dependency."""

import ast
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The layers above the core, and Drake itself. relaff_drake/commands/ is the CLI's wiring: it may
# import them (lazily, inside run) and pass the Drake-backed pieces into the core as functions.
FORBIDDEN = ("pydrake", "diagrams", "perception", "planning")

# Imports each named module in turn and reports, per module, the forbidden top-level packages that
# appeared in sys.modules with it (or the import error).
_CHECK = """
import importlib, json, sys
forbidden = {forbidden!r}
report, seen = {{}}, set()
for name in {modules!r}:
    try:
        importlib.import_module(name)
    except Exception as e:
        report[name] = "import failed: %s: %s" % (type(e).__name__, e)
        continue
    now = {{m.split(".")[0] for m in sys.modules}} & set(forbidden)
    if now - seen:
        report[name] = sorted(now - seen)
    seen |= now
print(json.dumps(report))
"""


def core_modules() -> list[str]:
    """Every module under relaff_drake/ except relaff_drake/commands/, as dotted names."""
    names = []
    for path in sorted((ROOT / "relaff_drake").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[1] == "commands":
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def offenders(modules: list[str], extra_path: Path | None = None) -> dict:
    """{module: forbidden packages it brought in, or its import error}, from a fresh interpreter."""
    code = _CHECK.format(forbidden=FORBIDDEN, modules=modules)
    if extra_path is not None:
        code = f"import sys; sys.path.insert(0, {str(extra_path)!r})\n" + code
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_core_imports_neither_drake_nor_the_upper_layers():
    modules = core_modules()
    # The walk finds the modules the reviewer named, and not the command layer.
    assert {"relaff_drake.exploration", "relaff_drake.evaluation.recognition",
            "relaff_drake.evaluation.scenegen", "relaff_drake.cli", "relaff_drake.dc"} <= set(modules)
    assert not any(m.startswith("relaff_drake.commands") for m in modules)
    assert offenders(modules) == {}


def lazy_imports(path: Path) -> list[str]:
    """'line N: module' for every import statement in the file, at any depth (inside functions
    too), that names a forbidden package: a lazy import hides from the sys.modules check."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [f"line {node.lineno}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    return found


def test_no_core_module_imports_an_upper_layer_even_lazily():
    files = [p for p in sorted((ROOT / "relaff_drake").rglob("*.py")) if p.relative_to(ROOT).parts[1] != "commands"]
    found = {str(p.relative_to(ROOT)): hits for p in files if (hits := lazy_imports(p))}
    assert found == {}


def test_the_static_check_sees_an_import_inside_a_function(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import numpy\n\n\ndef g():\n    from planning.reachability import reachable\n    import pydrake.all\n")
    assert lazy_imports(f) == ["line 5: planning.reachability", "line 6: pydrake.all"]


def test_the_check_sees_a_module_that_imports_an_upper_layer(tmp_path):
    (tmp_path / "leaky_core.py").write_text("import relaff_drake.scene\n\n\ndef f():\n    return 1\n\n\nimport planning.goals\n")
    (tmp_path / "broken_core.py").write_text("raise RuntimeError('boom')\n")
    report = offenders(["relaff_drake.scene", "leaky_core", "broken_core"], extra_path=tmp_path)
    assert "planning" in report["leaky_core"]
    assert report["broken_core"].startswith("import failed: RuntimeError: boom")
    assert "relaff_drake.scene" not in report
