"""The paper's published numbers and files, in one place: read by params defaults, the report and the tests.

Facts of ``../shared/paper/gp_mpc_platooning.tex``: the identified transfer function
(eq. 11) and its ARX coefficients (Sec. 2.4), the hold-out RMSEs (Sec. 2.4), the
simulation parameters (Sec. 4.1) and the closed-loop Tables 1-3; and the files its
authors published (MIT licence; not redistributed here) with their sha256.
"""

from pathlib import Path

#: eq. (11): the delayed second-order human response identified from G1
EQ11 = {"K": 1.0, "Tz": 6.96, "gamma": 0.65, "Tw": 4.76, "Td": 0.512}
#: Sec. 2.4: eq. (11) discretised (Pade(2) + ZOH at T = 0.1 s) to the ARX of eq. (3), as printed (4 decimals)
EQ11_ARX = {"c1": -3.0227, "c2": 3.3543, "c3": -1.6329, "c4": 0.3014,
            "b1": 0.0063, "b2": -0.0303, "b3": 0.0495, "b4": -0.0254}
#: Sec. 2.4: open-loop velocity RMSE (m/s) on the test runs of the ARX and of ARX + GP, and the improvement (%)
RMSE = {"arx": 1.88, "arx_gp": 1.21, "improvement_pct": 35.64}
#: Sec. 4.1: sample time (s), horizon, the chance constraint's probability
T, N, P_DEF = 0.1, 10, 0.95
#: Sec. 4.1: the cost weights of eq. (21a)
Q1, Q2, R = 5.0, 5.0, 10.0
#: Sec. 4.1: the AVs' acceleration (m/s^2) and velocity (m/s) limits
ACC_MIN, ACC_MAX, V_MIN, V_MAX = -5.0, 5.0, -35.0, 35.0

REPO = "https://raw.githubusercontent.com/CL2-UWaterloo/GP-MPC-of-Platooning/main/"
PAGE = "https://github.com/CL2-UWaterloo/GP-MPC-of-Platooning"

#: the driving-simulator logs (``fetch-paper-data``)
G1_URL = REPO + "GP_training/G1.mat"
G1_SHA256 = "630db2e3f957435eee62c32b7dab35e97feb4faa3eb5f36b26904814da8fae96"
G1 = Path("data_raw/G1.mat")

#: the nominal closed-loop run behind Table 2 (``fetch-reference``; the ``replay`` stage)
REFERENCE_URL = REPO + "ARX_simulation/20-10.mat"
REFERENCE_SHA256 = "d89fa474b8f38a8344425bb238baaf48e9e7a3556ba5834eb3404d385dc06f89"
REFERENCE = Path("data_raw/reference/published_nominal_braking.mat")

#: Tables 1-3 of the paper: final positions AV1, AV2, HV and the minimum HV-AV gap after 5 s (m).
TABLES = {
    "constant": {"nominal": [508.62, 452.84, 423.33, 29.51], "gp": [513.81, 460.97, 431.33, 29.64],
                 "csm": [504.66, 442.19, 406.30, 35.89]},
    "braking": {"nominal": [404.94, 373.08, 348.42, 20.68], "gp": [409.21, 384.64, 356.54, 23.07],
                "csm": [394.24, 346.29, 349.55, -3.26]},
}
