"""What the docs say about the tool is what the tool does (each claim read from the code or the
data it describes, so that a change of either fails here)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from groundtune.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _default(*argv: str, dest: str) -> object:
    parser = build_parser()
    args, _ = parser.parse_known_args(list(argv))
    return getattr(args, dest)


def test_example_session_readme_names_the_seed_its_journal_was_flown_with() -> None:
    text = (ROOT / "examples" / "paper_session" / "README.md").read_text(encoding="utf-8")
    header = json.loads((ROOT / "examples" / "paper_session" / "journal.jsonl")
                        .read_text(encoding="utf-8").splitlines()[0])
    seed = header["data"]["options"]["seed"]
    command = next(ln for ln in text.splitlines() if ln.strip().startswith("groundtune tune"))
    stated = re.search(r"--seed (\d+)", command)
    assert stated is not None and int(stated.group(1)) == seed, command


def test_readme_states_both_speedup_defaults() -> None:
    sitl_default = _default("sitl", dest="speedup")
    from groundtune.commands.tune import BUILTIN_SPEEDUP

    assert _default("tune", dest="speedup") is None  # resolved by --connect: 20 or 1
    tune_default = BUILTIN_SPEEDUP
    row = next(ln for ln in README.splitlines() if ln.startswith("| `groundtune sitl` |"))
    assert f"default {sitl_default:g} = real time" in row
    assert f"built-in SITL at {tune_default:g}" in row


def test_readme_documents_the_exit_codes_of_tune_replay_and_interrupts() -> None:
    tune = next(ln for ln in README.splitlines() if ln.startswith("| `groundtune tune` |"))
    replay = next(ln for ln in README.splitlines() if ln.startswith("| `groundtune replay"))
    assert "Exit 0 when converged, 1 when not" in tune and "exits 130" in tune
    assert "Exit 0 when at least one maneuver was identified, 1 when none" in replay
    assert "130 on Ctrl-C" in replay


def test_profiles_cite_only_files_in_the_repository() -> None:
    for profile in (ROOT / "groundtune" / "profiles").glob("*.toml"):
        comments = " ".join(ln for ln in profile.read_text().splitlines()
                            if ln.lstrip().startswith("#"))
        assert "shared notes" not in comments and "appendix" not in comments, profile.name
        for cited in re.findall(r"\b(?:docs|scenarios|examples)/[\w./-]+\.\w+", comments):
            assert (ROOT / cited.rstrip(".")).is_file(), (profile.name, cited)
