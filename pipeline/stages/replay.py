"""Stage ``replay``: the published nominal run, step by step -> reports/metrics/replay.json, reports/figures/replay/.

Every recorded state of ``replay.reference`` (``python -m pipeline fetch-reference``) is
fed to the nominal controller of each profile in ``replay.profiles``, in order
(:mod:`pipeline.mpc.replay`), with the ARX coefficients the published scripts used
(``replay.arx``); its first control is compared with the recorded one.  The counts
of steps within ``replay.tolerance`` tell which cost the published run was
produced with.  Without the file the metrics say so (``measured: false``).
"""

from pathlib import Path

import numpy as np
import scipy.io

from pipeline.common import config
from pipeline.report import figures as plots
from pipeline.common.atomic import Staged, file_digest
from pipeline.common.errors import PipelineError
from pipeline.hv.arx import ARX
from pipeline.mpc.engine import make_controller
from pipeline.mpc.replay import agreement, recorded_measurements, replay
from pipeline.mpc.scenario import reference_speed
from pipeline.paper import REFERENCE_SHA256
from pipeline.study.control import ClosedLoop

FIGURE = config.FIGURES / "replay" / "published_nominal.png"


def main(params):
    r = config.section(params, "replay")
    path = Path(r["reference"])
    with Staged() as out:
        if not path.is_file():
            metrics = {"measured": False, "reference": str(path),
                       "why": f"{path} not found: run `python -m pipeline fetch-reference` (or --from PATH)"}
            plots.save(plots.notice(f"replay not measured: {path} not found\n(python -m pipeline fetch-reference)"),
                       out.path(FIGURE))
            out.json(config.REPLAY_METRICS, metrics)
            print(f"replay: {metrics['why']}")
            return metrics
        digest = file_digest(path, "sha256")
        if digest != REFERENCE_SHA256:
            raise PipelineError(f"{path}: sha256 {digest} is not the published run's {REFERENCE_SHA256}")
        rec = scipy.io.loadmat(path)
        cl = ClosedLoop.from_params(params)
        s0 = cl.settings(kind="nominal")
        segments = cl.segments(r["scenario"])
        K = rec["av_accel"].shape[0]
        v_ref = np.array([np.full(s0.N, float(reference_speed(segments, k * s0.T))) for k in range(K)])
        measurements = recorded_measurements(rec["pp0"], rec["vv0"], rec["pp0_h_gp"], rec["vv0_h_gp"], v_ref)
        arx = ARX(c=r["arx"]["c"], b=r["arx"]["b"])
        metrics = {"measured": True, "reference": str(path), "sha256": digest, "steps": K, "profiles": {}}
        diffs = {}
        for profile in r["profiles"]:
            s = cl.settings(kind="nominal", profile=profile)
            controls = replay(make_controller("nominal", s, arx=arx), measurements)
            diffs[profile], summary = agreement(controls, rec["av_accel"], r["tolerance"])
            metrics["profiles"][profile] = {**summary, "settings": {k: getattr(s, k) for k in
                                                                    ("vel_change", "acc_change", "hard_gaps")}}
        plots.save(plots.replay_differences(diffs, r["tolerance"], title="published nominal run (braking): "
                                            "|first control - recorded| per step"), out.path(FIGURE))
        out.json(config.REPLAY_METRICS, metrics)
    print("replay: " + ", ".join(f"{p} {m['within_tolerance']}/{m['steps']} steps within {m['tolerance']} m/s^2 "
                                 f"(median {m['median_abs_difference']:.1e})" for p, m in metrics["profiles"].items()))
    return metrics
