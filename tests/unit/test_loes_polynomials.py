"""The LOES's transfer-function polynomials and the kinematic alpha (groundtune.core.loes),
shared by the ES match (es_problem, es_transient, es_start) and the ES prediction."""

from __future__ import annotations

import numpy as np

from groundtune.core.loes import (
    G0_M_S2,
    a_matrix,
    b_matrix,
    characteristic_polynomial,
    kinematic_alpha,
    loes_polynomials,
)

THETA = np.array([-7.5, 1.08, 0.19, -26.6, 0.55, -68.1])
S = 1j * 2.0 * np.pi * np.geomspace(0.2, 2.0, 9)
V0 = 24.384


def test_the_polynomials_are_the_state_space_responses() -> None:
    a, b = a_matrix(THETA), b_matrix(THETA)[:, 0]
    x = np.array([np.linalg.solve(s * np.eye(2) - a, b) for s in S])  # (M, 2) [alpha, q]
    n_alpha, n_q, den = loes_polynomials(THETA, S)
    assert np.max(np.abs(n_alpha / den - x[:, 0]) / np.abs(x[:, 0])) < 1e-12
    assert np.max(np.abs(n_q / den - x[:, 1]) / np.abs(x[:, 1])) < 1e-12
    dets = np.array([np.linalg.det(s * np.eye(2) - a) for s in S])
    assert np.max(np.abs(characteristic_polynomial(THETA, S) - dets) / np.abs(dets)) < 1e-12


def test_the_kinematic_alpha_inverts_the_output_equation() -> None:
    a, b = a_matrix(THETA), b_matrix(THETA)[:, 0]
    x = np.array([np.linalg.solve(s * np.eye(2) - a, b) for s in S])
    az = (V0 / G0_M_S2) * (S * x[:, 0] - x[:, 1])  # a_z [g] / eta of the LOES
    alpha = kinematic_alpha(x[:, 1], az, S, V0)
    assert np.max(np.abs(alpha - x[:, 0]) / np.abs(x[:, 0])) < 1e-12
    # another airspeed gives another alpha: the equation's scale is used
    assert np.max(np.abs(kinematic_alpha(x[:, 1], az, S, 2.0 * V0) - x[:, 0])
                  / np.abs(x[:, 0])) > 1e-2
