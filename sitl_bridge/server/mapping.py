"""PWM and joystick mappings of the SITL (docs/contracts.md, "MAVLink mapping of the SITL").

Stick (RC_CHANNELS.chan2_raw, µs)::

    eta_rad = -(pwm - RC2_TRIM) / (RC2_MAX - RC2_TRIM) * rad(STK_ELEV_MAX)   for pwm >= RC2_TRIM
    eta_rad = -(pwm - RC2_TRIM) / (RC2_TRIM - RC2_MIN) * rad(STK_ELEV_MAX)   for pwm <  RC2_TRIM

so pwm > trim is a pull (nose up, eta < 0). Elevator (SERVO_OUTPUT_RAW.servo2_raw, µs) likewise
with SERVO2_MIN/TRIM/MAX and SERVO2_DEFL: pwm > trim is trailing edge up (delta < 0). PWM values
are rounded to whole µs and clamped to [MIN, MAX]. MANUAL_CONTROL.x (-1000..1000, positive =
stick forward = push) maps to ``eta_rad = x / 1000 * rad(STK_ELEV_MAX)``, clamped to ±1000.
"""

from __future__ import annotations

import math

from sitl_bridge.params import ParamServer

__all__ = ["angle_to_pwm", "pwm_to_angle", "stick_pwm", "servo_pwm", "manual_x_to_eta"]


def angle_to_pwm(angle_rad: float, pwm_min: float, pwm_trim: float, pwm_max: float,
                 full_deg: float) -> int:
    """PWM [µs] of an angle [rad] (positive angle = PWM below trim), rounded and clamped."""
    ratio = -angle_rad / math.radians(full_deg)
    span = (pwm_max - pwm_trim) if ratio >= 0 else (pwm_trim - pwm_min)
    pwm = pwm_trim + ratio * span
    return int(round(min(pwm_max, max(pwm_min, pwm))))


def pwm_to_angle(pwm: float, pwm_min: float, pwm_trim: float, pwm_max: float,
                 full_deg: float) -> float:
    """Inverse of :func:`angle_to_pwm` [rad] (the ground station's conversion)."""
    span = (pwm_max - pwm_trim) if pwm >= pwm_trim else (pwm_trim - pwm_min)
    return -(pwm - pwm_trim) / span * math.radians(full_deg)


def stick_pwm(eta_rad: float, params: ParamServer) -> int:
    """RC_CHANNELS.chan2_raw [µs] of the stick ``eta_rad``."""
    return angle_to_pwm(eta_rad, params.get("RC2_MIN"), params.get("RC2_TRIM"),
                        params.get("RC2_MAX"), params.get("STK_ELEV_MAX"))


def servo_pwm(delta_rad: float, params: ParamServer) -> int:
    """SERVO_OUTPUT_RAW.servo2_raw [µs] of the elevator deflection ``delta_rad``."""
    return angle_to_pwm(delta_rad, params.get("SERVO2_MIN"), params.get("SERVO2_TRIM"),
                        params.get("SERVO2_MAX"), params.get("SERVO2_DEFL"))


def manual_x_to_eta(x: float, params: ParamServer) -> float:
    """Stick [rad] asked by MANUAL_CONTROL.x (positive = push = nose down)."""
    clamped = max(-1000.0, min(1000.0, float(x)))
    return clamped / 1000.0 * math.radians(params.get("STK_ELEV_MAX"))
