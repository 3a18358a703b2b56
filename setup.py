"""Build hook: the scenarios in the top-level ``scenarios/`` folder (the copy users read and the
README points to) are shipped in the wheel as package data under ``groundtune/scenarios/``, so that
one file is the single source and an installed ``groundtune tune`` finds them in any folder.
Everything else is declared in ``pyproject.toml``.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithScenarios(build_py):
    """``build_py`` that also copies ``scenarios/*.toml`` (and its README) into the package."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the repository's scenarios/ directly
        source = ROOT / "scenarios"
        files = sorted(source.glob("*.toml"))
        if not files:
            raise RuntimeError(f"no scenario files in {source}: the wheel would ship none")
        dest = Path(self.build_lib) / "groundtune" / "scenarios"
        self.mkpath(str(dest))
        for f in [*files, source / "README.md"]:
            self.copy_file(str(f), str(dest / f.name))


setup(cmdclass={"build_py": BuildPyWithScenarios})
