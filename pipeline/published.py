"""The files the paper's authors published (MIT licence; not redistributed here): where they are and their sha256."""

from pathlib import Path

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
