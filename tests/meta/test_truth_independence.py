"""The truth comes from no estimator: nothing under sitl_bridge imports groundtune's identifier.

Every ``import``/``from ... import`` (module level or inside functions, relative ones resolved)
and every ``importlib.import_module``/``__import__`` call with a literal name, in every module of
``sitl_bridge``, is checked against the forbidden packages. sitl_bridge may use
``groundtune.errors`` and ``groundtune.core.excitation`` (the multisine), nothing that identifies
or runs a session.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = tuple(f"groundtune.core.{m}" for m in
                  ("identify", "loes", "regression", "delay", "fourier", "metrics")) + (
    "groundtune.session", "groundtune.link")
KNOWN_EXCEPTIONS: dict[str, set[str]] = {
    # none: the server CLI's signing-key loader is groundtune.signing_key (errors only) and its
    # scenario reader sitl_bridge.scenario_sim (issue 18)
}


def _resolve(module: str | None, level: int, package: str) -> str:
    if level == 0:
        return module or ""
    base = package.split(".")[: len(package.split(".")) - level + 1]
    return ".".join([*base, module] if module else base)


def imported_modules(source: str, package: str) -> list[str]:
    """Every module name ``source`` imports (``package`` resolves relative imports)."""
    names: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module, node.level, package)
            names.append(base)
            names += [f"{base}.{a.name}" for a in node.names]  # from groundtune.core import loes
        elif isinstance(node, ast.Call):
            func = node.func
            fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if fname in ("import_module", "__import__") and node.args and isinstance(
                    node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                names.append(node.args[0].value)
    return names


def forbidden_imports(source: str, package: str) -> list[str]:
    """The forbidden packages (entries of FORBIDDEN) that ``source`` imports from."""
    return sorted({f for n in imported_modules(source, package) for f in FORBIDDEN
                   if n == f or n.startswith(f + ".")})


def _sitl_modules() -> list[Path]:
    return sorted((ROOT / "sitl_bridge").rglob("*.py"))


def test_the_checker_catches_every_import_form() -> None:
    src = ("import groundtune.core.loes\n"
           "from groundtune.core import identify, excitation\n"
           "from groundtune.session.scenario import load_scenario\n"
           "def f():\n    from groundtune.core.fourier import x\n"
           "import importlib\nimportlib.import_module('groundtune.link.tlog')\n"
           "from groundtune.errors import ScenarioError\n"
           "from groundtune.core.excitation import generate\n")
    assert forbidden_imports(src, "sitl_bridge.truth") == [
        "groundtune.core.fourier", "groundtune.core.identify", "groundtune.core.loes",
        "groundtune.link", "groundtune.session"]
    assert forbidden_imports("from ...groundtune.core import delay\n", "a.b.c") == []
    assert "groundtune.core.excitation" not in forbidden_imports(src, "sitl_bridge")


def test_there_are_modules_to_check() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in _sitl_modules()}
    assert "sitl_bridge/truth/__init__.py" in names and "sitl_bridge/cli.py" in names
    for path, allowed in KNOWN_EXCEPTIONS.items():  # an exception that is no longer needed goes
        found = set(forbidden_imports((ROOT / path).read_text(encoding="utf-8"), "x"))
        assert allowed <= found, f"{path} no longer imports {allowed - found}: drop the exception"


@pytest.mark.parametrize("path", _sitl_modules(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_sitl_bridge_imports_nothing_of_the_identifier(path: Path) -> None:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    package = ".".join(parts if parts[-1] == "__init__" else parts[:-1]).removesuffix(
        ".__init__")
    bad = set(forbidden_imports(path.read_text(encoding="utf-8"), package))
    bad -= KNOWN_EXCEPTIONS.get(rel.with_suffix(".py").as_posix(), set())
    assert not bad, f"{rel}: imports {bad} (the truth must not depend on the estimator)"


def test_computing_the_truth_loads_no_identifier_module() -> None:
    """Transitively too: a fresh interpreter computes the truth (linear and nonlinear) and the
    CLI's truth report, then lists the forbidden modules it loaded. (The CLI's parser also
    registers the MAVLink server, which loads groundtune.link: see KNOWN_EXCEPTIONS.)"""
    import subprocess
    import sys

    code = ("import sys, math\n"
            "from sitl_bridge.truth import truth\n"
            "from argparse import Namespace\n"
            "from sitl_bridge.cli import truth_report\n"
            "r = truth(-0.1, 0.05, confirm=True)\n"
            "truth_report(Namespace(scenario='scenarios/paper_baseline.toml', gains=[0.0, 0.0],\n"
            "    gain=None, band=None, amplitude_deg=None, responses=['q', 'az'],\n"
            "    method='both', points=40, airspeed=24.384, altitude=304.8))\n"
            f"bad = [m for m in sys.modules if m.startswith({FORBIDDEN!r})]\n"
            "print('FORBIDDEN', sorted(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=300).stdout
    assert "FORBIDDEN []" in out, out[-2000:]
