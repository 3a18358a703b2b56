"""Convert the NASA FASER (Ultra Stick 120) wind-tunnel database into sitl_bridge's data file.

Source: UASLab/OpenFlight ``Simulation/Libraries/UltraStick120_Aero.mat`` (last changed in commit
05ca28e), MIT licence, copyright 2015 UASLab. The ``.mat`` is read from the shared data folder
and never committed; this script writes

- ``sitl_bridge/data/ultrastick120_aero.npz``: every table in native units (degrees for angle
  breakpoints, as in the source), static-table α breakpoints shifted to the **native** α
  (table α − 2°), the one corrupt row repaired;
- ``sitl_bridge/data/ultrastick120_aero.txt``: provenance, conventions and the MIT licence text.

Usage::

    python scripts/convert_aero.py [--mat PATH] [--license PATH] [--out-dir DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MAT = ROOT.parent / "shared" / "data" / "UltraStick120_Aero.mat"
DEFAULT_LICENSE = ROOT.parent / "shared" / "data" / "UltraStick120_Aero.LICENSE"
DEFAULT_OUT = ROOT / "sitl_bridge" / "data"

ALPHA_SHIFT_DEG = 2.0  # static tables: native alpha = table alpha - 2 deg
STATIC_TABLES = ("C6_bas", "dC3_ele", "dC1_ail", "dC2_rud", "dC3_flap", "dC6_pow", "dC6_asym")
ROTARY_TABLES = {"dC3_p": "phat", "dC3_r": "rhat"}
STATIC_AXES = {
    "C6_bas": ("beta",),
    "dC3_ele": ("ele", "J"),
    "dC1_ail": ("beta", "ail"),
    "dC2_rud": ("beta", "rud", "J"),
    "dC3_flap": ("flap", "J"),
    "dC6_pow": ("beta", "J"),
    "dC6_asym": ("beta",),
}
DAMPDER = ("Clp", "CLq", "Cmq", "CYr", "Cnr", "Cnp", "Clr")

PROVENANCE = """\
ultrastick120_aero.npz -- NASA FASER (Hangar 9 Ultra Stick 120) aerodynamic database

Source: UASLab/OpenFlight, Simulation/Libraries/UltraStick120_Aero.mat @ 05ca28e (2015-03-25),
wind-tunnel data from NASA Langley Research Center's 12-Foot Low Speed Tunnel (2006, 2011).
Converted by scripts/convert_aero.py of this project (numbers only; no code taken).

Conventions
- Stability-axis coefficients: forces [CD, CY, CL], moments [Cl, Cm, Cn]; standard signs.
- Angle and deflection breakpoints in degrees; J = V/(nD); rates nondimensional
  (phat = p b/2V, rhat = r b/2V).
- ALPHA CONVENTION: the static tables (C6_bas, dC3_ele, dC1_ail, dC2_rud, dC3_flap, dC6_pow,
  dC6_asym) carry alpha breakpoints shifted by +2 deg in the source file. In this file their
  `<table>__alpha` arrays hold the NATIVE alpha = table alpha - 2 deg, matching the rotary tables
  (dC3_p, dC3_r), which are stored unshifted.
- C6_bas__data is the source's `sym_data` (the lateral-symmetric baseline) when present.
- Repaired entry: dC3_ele at J = 0.389, native alpha = -5 deg, de = -10 deg was corrupt
  (CL +4.35, CD -0.81); it is replaced by the linear extrapolation from alpha = 0 and 5 deg.
- Rotary tables hold positive rates only, rudder negative deflections only, aileron positive
  deflections only: the model mirrors them with sign.
- dampder__<name>: DATCOM scalar damping derivatives (per nondimensional rate).

Licence of the source data:

{license}
"""


def _struct_fields(obj: Any) -> dict[str, Any]:
    return {name: getattr(obj, name) for name in obj._fieldnames}


def convert(mat: dict[str, Any]) -> dict[str, np.ndarray]:
    """Turn the loaded ``.mat`` dictionary into flat, named arrays (native α)."""
    out: dict[str, np.ndarray] = {}
    for name in STATIC_TABLES:
        fields = _struct_fields(mat[name])
        data = np.asarray(fields["data"], dtype=np.float64)
        if name == "C6_bas" and "sym_data" in mat:
            data = np.asarray(mat["sym_data"], dtype=np.float64)
        out[f"{name}__data"] = data
        out[f"{name}__alpha"] = np.asarray(fields["alpha"], dtype=np.float64) - ALPHA_SHIFT_DEG
        for axis in STATIC_AXES[name]:
            out[f"{name}__{axis}"] = np.asarray(fields[axis], dtype=np.float64)
    for name, axis in ROTARY_TABLES.items():
        fields = _struct_fields(mat[name])
        out[f"{name}__data"] = np.asarray(fields["data"], dtype=np.float64)
        out[f"{name}__alpha"] = np.asarray(fields["alpha"], dtype=np.float64)
        out[f"{name}__{axis}"] = np.asarray(fields[axis], dtype=np.float64)
    damp = _struct_fields(mat["dampder"])
    for name in DAMPDER:
        out[f"dampder__{name}"] = np.asarray(float(damp[name]))
    _repair_elevator(out)
    return out


def _repair_elevator(out: dict[str, np.ndarray]) -> None:
    """Replace the corrupt J≈0.389, α=−5°, δe=−10° row by extrapolation in α."""
    data = out["dC3_ele__data"]
    j = int(np.argmin(np.abs(out["dC3_ele__J"] - 0.389)))
    e = int(np.argmin(np.abs(out["dC3_ele__ele"] + 10.0)))
    a = out["dC3_ele__alpha"]
    slope = (data[2, e, j, :] - data[1, e, j, :]) / (a[2] - a[1])
    data[0, e, j, :] = data[1, e, j, :] + slope * (a[0] - a[1])


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: read the .mat, write the .npz and the provenance text."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mat", type=Path, default=DEFAULT_MAT)
    parser.add_argument("--license", type=Path, default=DEFAULT_LICENSE)
    parser.add_argument("--out-dir", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    mat = scipy.io.loadmat(str(args.mat), squeeze_me=True, struct_as_record=False)
    arrays = convert(mat)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out_dir / "ultrastick120_aero.npz", **arrays)  # type: ignore[arg-type]
    text = PROVENANCE.format(license=args.license.read_text().strip())
    (args.out_dir / "ultrastick120_aero.txt").write_text(text)
    print(f"wrote {len(arrays)} arrays to {args.out_dir / 'ultrastick120_aero.npz'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
