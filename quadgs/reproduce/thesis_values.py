"""The thesis's published numbers, transcribed once, each with the table or equation it is from.

Source: ``shared/reference/thesis.txt`` (a lossy text extraction). Where the extraction lost a
minus sign, the sign is restored from the physics and the comment says so. The firmware's
gains (A.4) are not restated here: they live in :class:`simulator.params.FirmwareParams`.
"""

from __future__ import annotations

#: Table 6.1, per motor M1..M4: linearization point PWM0 [us], static gain k [(rad/s)/us],
#: equivalent dead zone PWM_deq [us].
TABLE_6_1: tuple[tuple[float, float, float], ...] = (
    (1254.2, 2.53, 1094.6),
    (1250.0, 2.56, 1092.1),
    (1265.9, 3.47, 1149.3),
    (1322.9, 2.53, 1163.4),
)

#: Eq 6.7b (also the input matrix of eq 10.1): B of the 12-state model [per us], rows
#: (u, v, w, p, q, r, x, y, z, phi, theta, psi), columns PWM1..PWM4. The extraction lost
#: every minus sign; restored from MODEL.md's equations: thrust acts along -z body, so
#: dw/dt falls with every PWM (row w all negative); Mx = (F2 - F4) d, so M4 rolls left
#: (p row, column 4 negative); My = (F1 - F3) d (q row, column 3 negative);
#: Mz = K (F1 - F2 + F3 - F4) (r row, columns 2 and 4 negative).
EQ_6_7B: tuple[tuple[float, float, float, float], ...] = (
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (-0.0307, -0.0310, -0.0421, -0.0307),
    (0.0, 1.0851, 0.0, -1.0743),
    (1.0742, 0.0, -1.4713, 0.0),
    (0.0483, -0.0488, 0.0661, -0.0483),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0),
)

#: Eq 6.8b: the lever-arm rows of D (accelerometer x, y) [m/s^2 per us]. Signs restored:
#: the IMU sits 5.2 cm above the centre of mass and reads minus its lever-arm acceleration
#: domega/dt x r, so a_x = +0.052 dq/dt and a_y = -0.052 dp/dt.
EQ_6_8B_ACCEL: tuple[tuple[float, float, float, float], ...] = (
    (0.0559, 0.0, -0.0765, 0.0),
    (0.0, -0.0564, 0.0, 0.0559),
)

#: 6.3, the text after eq 6.8: which states each output model can observe.
OBSERVABLE_STATES: dict[str, tuple[str, ...]] = {
    "forces": ("p", "q", "r", "psi"),  # eq 6.7: "four observable states [P, Q, R, psi]"
    "gravity": ("p", "q", "r", "phi", "theta", "psi"),  # eq 6.8: six
}
#: 6.3: "It is confirmed that both models are fully controllable."
FULLY_CONTROLLABLE = True

#: Table 8.1: closed-loop poles of the 12-state continuous LQR (eq 8.5) [rad/s], (real, imag).
#: The extraction kept the table's minus signs.
TABLE_8_1: tuple[tuple[float, float], ...] = (
    (-182.18, 0.0),
    (-152.69, 0.0),
    (-7.26, 0.0),
    (-1.06, 0.96),
    (-1.06, -0.96),
    (-0.75, 0.90),
    (-0.75, -0.90),
    (-0.75, 0.90),
    (-0.75, -0.90),
    (-1.10, 0.0),
    (-1.41, 0.0),
    (-1.41, 0.0),
)

#: Table 8.2: rise time (to 90 %) and settling time (within 2 %) [s] of the unit steps of
#: figure 8.5. The psi column's header was lost in extraction; its values are the fourth.
TABLE_8_2: dict[str, dict[str, float]] = {
    "X": {"rise_s": 3.64, "settling_s": 5.22},
    "Y": {"rise_s": 3.56, "settling_s": 4.72},
    "Z": {"rise_s": 1.58, "settling_s": 2.70},
    "psi": {"rise_s": 2.24, "settling_s": 3.82},
}

#: Table 9.1: complementary filters, per angle: MSE [deg^2], std and mean of the error [deg].
TABLE_9_1: dict[str, dict[str, dict[str, float]]] = {
    "first_complementary": {
        "phi": {"mse": 76.69, "std": 8.25, "mean": 3.03},
        "theta": {"mse": 42.30, "std": 6.50, "mean": 3.08},
        "psi": {"mse": 665.34, "std": 25.34, "mean": 2.67},
    },
    "passive_complementary": {
        "phi": {"mse": 35.10, "std": 2.14, "mean": 5.32},
        "theta": {"mse": 12.61, "std": 1.83, "mean": 3.04},
        "psi": {"mse": 161.06, "std": 3.06, "mean": 12.31},
    },
    "passive_bias": {
        "phi": {"mse": 6.73, "std": 2.36, "mean": 1.07},
        "theta": {"mse": 7.12, "std": 2.66, "mean": 0.19},
        "psi": {"mse": 3.57, "std": 0.80, "mean": 1.82},
    },
}

#: Table 9.2: Kalman filters, same columns as table 9.1. The EKF with bias states (eq 9.16)
#: has no published row ("no significant improvement" over the EKF).
TABLE_9_2: dict[str, dict[str, dict[str, float]]] = {
    "linear_kalman": {
        "phi": {"mse": 29.91, "std": 4.80, "mean": 2.62},
        "theta": {"mse": 9.70, "std": 3.09, "mean": 0.40},
        "psi": {"mse": 104.47, "std": 7.38, "mean": 7.06},
    },
    "improved_kalman": {
        "phi": {"mse": 5.08, "std": 1.85, "mean": 1.28},
        "theta": {"mse": 4.22, "std": 1.59, "mean": 1.32},
        "psi": {"mse": 99.22, "std": 7.31, "mean": 6.75},
    },
    "ekf": {
        "phi": {"mse": 4.20, "std": 2.02, "mean": 0.33},
        "theta": {"mse": 3.19, "std": 1.78, "mean": 0.12},
        "psi": {"mse": 1.07, "std": 1.02, "mean": 0.13},
    },
}

#: Captions of the figures ``quadgs reproduce --report`` regenerates.
CAPTIONS: dict[str, str] = {
    "fig_8_5": "Figure 8.5: Closed Loop step Response.",
    "fig_9_3": "Figure 9.3: Attitude Estimation with Complementary Filters.",
    "fig_9_4": "Figure 9.4: Passive Filter with Bias Compensation.",
    "fig_9_8": "Figure 9.8: Attitude Estimation with Kalman Filters.",
    "fig_10_5": "Figure 10.5: Discrete Closed Loop Response to Initial Conditions.",
}
