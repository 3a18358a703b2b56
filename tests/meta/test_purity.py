"""The pure packages touch no file, OS, clock, network or import machinery (read with ``ast``).

Pure: ``groundtune/core``, ``groundtune/protocol``, ``sitl_bridge/model``, ``sitl_bridge/fcs``
-- numpy/scipy numerics and sans-I/O state machines, everything passed in. Forbidden there:

- importing a module of :data:`FORBIDDEN_MODULES` (files, OS, clocks, sockets, processes,
  threads, dynamic imports, the MAVLink and Rerun libraries, printing to a stream);
- calling a builtin of :data:`FORBIDDEN_CALLS` (``open``, ``print``, ``__import__`` ...);
- calling a numpy/scipy file function (:data:`FORBIDDEN_ATTRIBUTES`: ``np.load``, ``np.save``,
  ``np.loadtxt``, ``scipy.io.loadmat`` ...) or a file method on any object (``.tofile``,
  ``.read_text`` ...).

Data files are read at the edges and the arrays passed in.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PURE_PACKAGES = ("groundtune/core", "groundtune/protocol", "sitl_bridge/model", "sitl_bridge/fcs")

FORBIDDEN_MODULES = frozenset({
    "os", "pathlib", "io", "importlib", "socket", "time", "asyncio", "subprocess", "pymavlink",
    "rerun", "threading", "multiprocessing", "mavsdk", "sys", "shutil", "tempfile", "glob",
    "pickle", "shelve", "tomllib", "json", "csv", "logging", "signal", "select", "selectors",
    "datetime", "urllib", "http", "builtins", "pkgutil", "runpy", "zipfile", "gzip", "h5py",
    "scipy.io", "numpy.lib.npyio", "matplotlib",
})
FORBIDDEN_CALLS = frozenset({"open", "print", "input", "__import__", "exec", "eval",
                             "compile", "breakpoint"})
#: Attribute calls forbidden on any object (file methods) ...
FORBIDDEN_METHODS = frozenset({"tofile", "fromfile", "read_text", "read_bytes", "write_text",
                               "write_bytes", "loadmat", "savemat"})
#: ... and module functions forbidden when called on numpy (``np``/``numpy``).
FORBIDDEN_ATTRIBUTES = frozenset({"load", "save", "savez", "savez_compressed", "loadtxt",
                                  "savetxt", "genfromtxt", "fromfile", "memmap", "fromregex",
                                  "DataSource"})
_NUMPY_NAMES = frozenset({"np", "numpy"})


def _module_forbidden(name: str) -> bool:
    return any(name == m or name.startswith(m + ".") for m in FORBIDDEN_MODULES)


def violations(source: str, filename: str = "<probe>") -> list[str]:
    """Every forbidden import or call in ``source``, as ``line: what``."""
    tree = ast.parse(source, filename=filename)
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [f"{node.lineno}: import {a.name}" for a in node.names
                      if _module_forbidden(a.name)]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            if any(_module_forbidden(n) for n in names):
                found.append(f"{node.lineno}: from {node.module} import ...")
        elif isinstance(node, ast.Call):
            found += _call_violations(node)
    return found


def _call_violations(node: ast.Call) -> list[str]:
    func = node.func
    if isinstance(func, ast.Name) and func.id in FORBIDDEN_CALLS:
        return [f"{node.lineno}: {func.id}()"]
    if isinstance(func, ast.Attribute):
        if func.attr in FORBIDDEN_METHODS:
            return [f"{node.lineno}: .{func.attr}()"]
        owner = func.value
        if (isinstance(owner, ast.Name) and owner.id in _NUMPY_NAMES
                and func.attr in FORBIDDEN_ATTRIBUTES):
            return [f"{node.lineno}: {owner.id}.{func.attr}()"]
    return []


PURE_FILES = sorted(p for pkg in PURE_PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_the_pure_packages_are_found() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in PURE_FILES}
    assert {"groundtune/core/tuner.py", "groundtune/protocol/params.py",
            "sitl_bridge/model/aerodynamics.py", "sitl_bridge/fcs/sas.py"} <= names


@pytest.mark.parametrize("path", PURE_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_pure_module_touches_no_file_os_or_import_machinery(path: Path) -> None:
    bad = violations(path.read_text(encoding="utf-8"), str(path))
    assert not bad, f"{path.relative_to(ROOT)}: {bad}"


@pytest.mark.parametrize("probe", [
    "import socket", "from time import monotonic", "import os.path", "from pathlib import Path",
    "import importlib", "from importlib import resources", "from io import BytesIO",
    "import scipy.io", "from scipy import io", "from scipy.io import loadmat",
    "def f():\n    import threading", "x = open('f')", "print(1)", "m = __import__('os')",
    "import numpy as np\nnp.load('t.npz')", "numpy.save('t', a)", "np.loadtxt('t.csv')",
    "a.tofile('x')", "p.read_text()",
])
def test_the_check_sees_each_kind_of_access(probe: str) -> None:
    assert violations(probe) != [], probe


@pytest.mark.parametrize("probe", [
    "import numpy as np\nnp.linalg.solve(a, b)", "from scipy import signal", "import math",
    "from dataclasses import dataclass", "x = load(table)", "tables.load()",
])
def test_the_check_lets_numerics_through(probe: str) -> None:
    assert violations(probe) == [], probe
