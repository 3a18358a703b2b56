"""The onboard excitation command (COMMAND_LONG MAV_CMD_USER_1 = 31010) → ExcitationSpec.

Arguments: param1 shape code (0 multisine, 1 sweep, 2 3211, 3 doublet), param2 amplitude [deg of
elevator command], param3 duration [s], param4 f_min [Hz], param5 f_max [Hz], param6 sign-pair
gap [s] (0: one signal; > 0: the signal, this gap, then the signal negated, as one maneuver of
2 x duration + gap, one EXC START/END), param7 multisine pre-roll [s] (0: none; > 0: the
period's last param7 s, then the period, one maneuver of pre-roll + duration). A NaN argument
(or, for param2–param5, 0) takes the value of the parameter EXC_SHAPE, EXC_AMP, EXC_DUR,
EXC_FMIN, EXC_FMAX, EXC_GAP, EXC_PRE (param6 = 0 is "no pair" and param7 = 0 "no pre-roll", so
a command that leaves them at 0, as before they existed, plays one signal whatever EXC_GAP and
EXC_PRE say). Values are checked against those parameters' bounds and f_min < f_max, and
rounded to 7 significant digits (they travel as float32).
"""

from __future__ import annotations

import math

from groundtune.core.excitation import SHAPE_CODES, ExcitationSpec
from sitl_bridge.params import ParamServer

__all__ = ["SHAPE_CODES", "make_spec"]

_NAMES = {code: name for name, code in SHAPE_CODES.items()}
_ARG_PARAMS = ("EXC_SHAPE", "EXC_AMP", "EXC_DUR", "EXC_FMIN", "EXC_FMAX", "EXC_GAP", "EXC_PRE")
_ZERO_IS_A_VALUE = (0, 5, 6)  # shape 0 (multisine), gap 0 (no pair), pre-roll 0 (none): values


def _resolve(args: list[float], params: ParamServer) -> list[float]:
    values = []
    for i, name in enumerate(_ARG_PARAMS):
        arg = args[i] if i < len(args) else math.nan
        use_param = math.isnan(arg) or (i not in _ZERO_IS_A_VALUE and arg == 0.0)
        # float32 on the wire: 0.1 arrives as 0.10000000149, which would drop the 1/T harmonic
        # of a 10-s multisine from a 0.1-Hz band; keep the decimal value that was meant
        value = float(f"{(params.get(name) if use_param else arg):.7g}")
        spec = params.spec(name)
        if not spec.minimum <= value <= spec.maximum:
            raise ValueError(f"{name} argument {value:g} outside "
                             f"[{spec.minimum:g}, {spec.maximum:g}] {spec.unit}".rstrip())
        values.append(value)
    return values


def make_spec(args: list[float], params: ParamServer) -> ExcitationSpec:
    """The ExcitationSpec asked by a MAV_CMD_USER_1's param1..param7.

    Raises
    ------
    ValueError
        Unknown shape code, an argument outside its parameter's bounds, or f_min ≥ f_max.
    """
    shape_code, amp_deg, dur_s, f_min, f_max, gap_s, preroll_s = _resolve(args, params)
    if shape_code != int(shape_code) or int(shape_code) not in _NAMES:
        raise ValueError(f"shape code {shape_code:g} unknown; valid: "
                         + ", ".join(f"{c} {n}" for c, n in sorted(_NAMES.items())))
    if not f_min < f_max:
        raise ValueError(f"f_min {f_min:g} Hz must be below f_max {f_max:g} Hz")
    return ExcitationSpec(shape=_NAMES[int(shape_code)],  # type: ignore[arg-type]
                          amplitude_rad=math.radians(amp_deg), duration_s=dur_s,
                          f_min_hz=f_min, f_max_hz=f_max, sign_pair_gap_s=gap_s,
                          preroll_s=preroll_s)
