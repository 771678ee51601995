"""Hold-out evaluation of ARX+GP, the paper's protocol (Sec. 2.4) and beyond.

``one-step`` (eq. 9b): ``v_ARX(k) + mu(a_{k-1})`` with the *measured* a_{k-1},
the paper's RMSE.  Two free runs, with no HV measurement after the start:

``free_run`` (the MPC's horizon model, eq. 21d-e and the plant eq. 13)
    the ARX recursion runs on its own predictions and the GP mean is added to
    its output, evaluated at the predicted previous state ``(v_ARX(k-1), v_L(k-1))``;
``free_run_fed_back``
    the corrected velocity ``v_ARX + mu`` is also fed back into the ARX
    history.  The ARX of eq. (11) has ``1 + sum(c) ~ 1e-4`` (a pole next to
    z = 1), so any bias in the correction is integrated and this form drifts;
    it is reported to show why the MPC keeps the two parts separate.

Coverage of the +/-2 sigma band and the NLPD use the predictive variance of a
measurement (latent + noise).
"""

import numpy as np

from pipeline.gp.discrepancy import INPUTS
from pipeline.common.scoring import rmse


def one_step(rows, gp):
    """Eq. (9b) prediction on discrepancy rows of one run: ``(pred, var_y)``."""
    mean, var = gp.predict(rows[list(INPUTS)].to_numpy(), include_noise=True)
    return rows.v_arx.to_numpy() + mean, var


def free_run(arx, gp, v_leader):
    """Eq. (13a) in free run: ``v_ARX(k) + mu(v_ARX(k-1), v_L(k-1))``, samples k >= 1."""
    u = np.asarray(v_leader, dtype=float)
    v = arx.simulate(u)
    return v[1:] + gp.mean(np.column_stack([v[:-1], u[:-1]]))


def free_run_fed_back(arx, gp, v_leader):
    """ARX+GP on its own corrected output (the corrected velocity is the ARX history), k >= 1."""
    def correction(k, vh_prev, vl_prev):
        return 0.0 if k == 0 else float(gp.mean([[vh_prev, vl_prev]])[0])

    return arx.simulate(v_leader, correction=correction)[1:]


def score_run(rows, gp, arx, v_leader):
    """Metrics of one test run (rows: its discrepancy rows, sorted by time).

    Returns
    -------
    dict
        ``rmse_arx``, ``rmse_arx_gp``, ``improvement_pct``, ``coverage_2sigma``,
        ``nlpd``, ``rmse_free_run`` and the number of scored samples.
    """
    y = rows.v_follower.to_numpy()
    ok = rows.valid.to_numpy()
    pred, var = one_step(rows, gp)
    err = y - pred
    free = free_run(arx, gp, v_leader)
    fed = free_run_fed_back(arx, gp, v_leader)
    r_arx, r_gp = rmse(rows.v_arx, y, ok), rmse(pred, y, ok)
    return {
        "rmse_arx": r_arx, "rmse_arx_gp": r_gp, "improvement_pct": 100.0 * (r_arx - r_gp) / r_arx,
        "coverage_2sigma": float(np.mean(np.abs(err[ok]) <= 2.0 * np.sqrt(var[ok]))),
        "nlpd": float(np.mean(0.5 * np.log(2 * np.pi * var[ok]) + 0.5 * err[ok] ** 2 / var[ok])),
        "rmse_free_run": rmse(free, y, ok), "rmse_free_run_fed_back": rmse(fed, y, ok), "samples": int(ok.sum()),
    }


def summarise(per_run):
    """Means over runs, and the improvement of the mean RMSEs (the paper's 35.64% figure)."""
    keys = ("rmse_arx", "rmse_arx_gp", "coverage_2sigma", "nlpd", "rmse_free_run", "rmse_free_run_fed_back")
    out = {f"{k}_mean": float(np.mean([r[k] for r in per_run.values()])) for k in keys}
    out["improvement_pct"] = 100.0 * (out["rmse_arx_mean"] - out["rmse_arx_gp_mean"]) / out["rmse_arx_mean"]
    return out


def holdout_one_step(frame, gp):
    """Eq. (9b) one-step scores of every test run of a discrepancy ``frame`` (:func:`one_step`), and their means.

    For a model whose free run is not the ARX's (the spacing model's, ``v_arx`` of the frame), the same
    protocol as :func:`score_run` without the velocity-only free runs.

    Returns
    -------
    dict
        ``runs``: ``{run_id: {rmse_model, rmse_model_gp, coverage_2sigma, samples}}``; ``mean`` of each score.
    """
    per = {}
    for run_id, rows in frame[frame.split == "test"].groupby("run_id", sort=True):
        y, ok = rows.v_follower.to_numpy(), rows.valid.to_numpy()
        pred, var = one_step(rows, gp)
        per[run_id] = {"rmse_model": rmse(rows.v_arx, y, ok), "rmse_model_gp": rmse(pred, y, ok),
                       "coverage_2sigma": float(np.mean(np.abs(y - pred)[ok] <= 2.0 * np.sqrt(var[ok]))),
                       "samples": int(ok.sum())}
    keys = ("rmse_model", "rmse_model_gp", "coverage_2sigma")
    return {"runs": per, "mean": {k: float(np.mean([r[k] for r in per.values()])) for k in keys} if per else {}}
