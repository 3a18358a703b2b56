"""The import graph: no cycle, and the directions the layout promises (ast, no imports run).

- No module imports itself through others (every import counts, function-level and
  ``TYPE_CHECKING`` ones too).
- groundtune's live path -- every module but ``groundtune.evaluation`` and the commands that
  run the evaluation or the simulator -- never reaches ``sitl_bridge``, not even transitively:
  ``tune --connect`` to a real aircraft must not need the simulator package.
- sitl_bridge uses only groundtune's pure, published pieces (:data:`SITL_MAY_USE`).
- Inside groundtune imports point inward: the pure core imports no outer layer, the sans-I/O
  protocol no I/O layer, and so on (:data:`LAYERS`).
"""

from __future__ import annotations

import pytest
from _imports import Import, all_imports, cycles, module_files, project_imports

#: What sitl_bridge may import from groundtune: errors, the excitation shapes, the maneuver
#: record the simulator fills, and the two small file readers (signing key, TOML document).
SITL_MAY_USE = frozenset({"groundtune.errors", "groundtune.core.excitation",
                          "groundtune.core.record", "groundtune.signing_key",
                          "groundtune.toml_file"})

#: groundtune modules that may reach sitl_bridge: the evaluation harness and the commands
#: that run it or the simulator.
MAY_REACH_SITL = ("groundtune.evaluation", "groundtune.commands.montecarlo",
                  "groundtune.commands.sitl")

#: Layer of each groundtune sub-package, inner (0) to outer; a module may import its own layer
#: and inner ones only (the first matching prefix counts). Top-level helpers (errors,
#: signing_key) are layer 0; the live driver ``session.app`` wires link, viz and protocol.
LAYERS = {"groundtune.session.app": 5,
          "groundtune.core": 0, "groundtune.errors": 0, "groundtune.signing_key": 0,
          "groundtune.toml_file": 0,
          "groundtune.protocol": 1, "groundtune.link": 2, "groundtune.session": 3,
          "groundtune.viz": 4, "groundtune.testing": 4, "groundtune.evaluation": 5,
          "groundtune.commands": 6, "groundtune.cli": 7, "groundtune.__main__": 7}


def _layer(module: str) -> int | None:
    for prefix, rank in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            return rank
    return None


def _reach(edges: list[Import]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.importer, set()).add(e.target)
    closure: dict[str, set[str]] = {}
    for start in graph:
        seen: set[str] = set()
        todo = [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        closure[start] = seen
    return closure


@pytest.fixture(scope="module")
def edges() -> list[Import]:
    return project_imports()


def test_the_graph_is_read(edges: list[Import]) -> None:
    names = module_files()
    assert "groundtune.core.tuner" in names and "sitl_bridge.sim" in names
    assert any(e.importer == "groundtune.core.tuner" for e in edges)
    assert all(e.target in names or e.target in ("groundtune", "sitl_bridge")
               for e in edges), [e for e in edges if e.target not in names][:5]


def test_no_import_cycle(edges: list[Import]) -> None:
    assert cycles(edges) == []


def test_a_cycle_is_found() -> None:
    fake = [Import("a", "b", 1), Import("b", "c", 1), Import("c", "a", 9), Import("c", "d", 2)]
    assert cycles(fake) == [["a", "b", "c"]]


def test_the_live_path_never_reaches_sitl_bridge(edges: list[Import]) -> None:
    reach = _reach(edges)
    bad = {m: sorted(t for t in targets if t.startswith("sitl_bridge"))[:3]
           for m, targets in reach.items()
           if m.startswith("groundtune") and not m.startswith(MAY_REACH_SITL)}
    assert {m: t for m, t in bad.items() if t} == {}


def test_sitl_bridge_uses_only_groundtunes_pure_published_pieces(edges: list[Import]) -> None:
    bad = sorted({(e.importer, e.target, e.line) for e in edges
                  if e.importer.startswith("sitl_bridge") and e.target.startswith("groundtune")
                  and e.target not in SITL_MAY_USE})
    assert bad == []


def test_groundtune_imports_point_inward(edges: list[Import]) -> None:
    bad = []
    for e in edges:
        src, dst = _layer(e.importer), _layer(e.target)
        if src is not None and dst is not None and dst > src:
            bad.append((e.importer, e.target, e.line))
    assert sorted(set(bad)) == []


#: The modules that may import rerun (lazily): the sink and its viewer layout.
RERUN_MODULES = frozenset({"groundtune.viz.rerun_sink", "groundtune.viz.rerun_blueprint"})


def test_only_the_rerun_sink_imports_rerun() -> None:
    users = {e.importer for e in all_imports() if e.target.split(".")[0] == "rerun"}
    assert users == RERUN_MODULES
