"""The Ultra Stick 120's aerodynamic data file, read at the edge of the pure model.

``sitl_bridge/data/ultrastick120_aero.npz`` (made by ``scripts/convert_aero.py`` from the NASA
FASER tunnel tables) is read here; :class:`sitl_bridge.model.aerodynamics.AeroModel` gets the
arrays. The model packages themselves touch no file.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
from numpy.typing import NDArray

from sitl_bridge.model.aerodynamics import (
    DATA_FILE,
    DEFAULT_CALIBRATION,
    AeroCalibration,
    AeroModel,
)

__all__ = ["load_tables", "default_aero"]


def load_tables() -> dict[str, NDArray[np.float64]]:
    """Read the project's aerodynamic data file into a dict of arrays."""
    ref = resources.files("sitl_bridge").joinpath("data", DATA_FILE)
    with resources.as_file(ref) as path, np.load(path) as npz:
        return {key: np.asarray(npz[key], dtype=np.float64) for key in npz.files}


def default_aero(calibration: AeroCalibration = DEFAULT_CALIBRATION,
                 advance_ratio: float = 0.7) -> AeroModel:
    """The table aerodynamics of the project's data file."""
    return AeroModel(load_tables(), calibration, advance_ratio)
