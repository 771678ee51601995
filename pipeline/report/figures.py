"""Figures written by the stages (matplotlib, no display)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save(fig, path):
    """Save a figure as PNG (to a path from :class:`pipeline.common.atomic.Staged`) and close it."""
    fig.savefig(path, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def velocity_traces(time, measured, models, title, band=None, ylabel="HV velocity [m/s]", measured_label="measured HV",
                    band_color="tab:orange"):
    """Measured HV velocity against model predictions, optionally with a +/-2 sigma band.

    Parameters
    ----------
    time, measured : array_like
    models : dict
        ``{label: prediction}``.
    band : tuple, optional
        ``(center, two_sigma, label)`` drawn as a shaded band.
    ylabel, measured_label : str
        Axis and legend labels (e.g. for a gap instead of a velocity).
    """
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(time, measured, color="k", lw=1.2, label=measured_label)
    if band is not None:
        center, half, label = band
        ax.fill_between(time, center - half, center + half, color=band_color, alpha=0.25, lw=0, label=label)
    for (label, pred), color in zip(models.items(), ("tab:blue", "tab:orange", "tab:green", "tab:red")):
        ax.plot(time, pred, lw=1.0, color=color, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def platoon(traj, title, delta):
    """Velocities (HV with its 2 sigma band), positions and gaps, as in the paper's Figs. 4-7."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = traj["time"]
    av_cols = [c for c in traj.columns if c.startswith("v_av")]
    for c in av_cols:
        axes[0].plot(t, traj[c], lw=1.1, label=f"AV {c[4:]}")
    axes[0].plot(t, traj["v_hv"], color="k", lw=1.1, label="HV")
    axes[0].fill_between(t, traj["v_hv"] - traj["v_hv_2sigma"], traj["v_hv"] + traj["v_hv_2sigma"],
                         color="0.6", alpha=0.35, lw=0, label="HV +/- 2 sigma")
    axes[0].plot(t, traj["v_ref"], "--", color="tab:red", lw=0.8, label="reference")
    axes[0].set_ylabel("velocity [m/s]")
    for c in [c for c in traj.columns if c.startswith("p_av")]:
        axes[1].plot(t, traj[c], lw=1.1, label=f"AV {c[4:]}")
    axes[1].plot(t, traj["p_hv"], color="k", lw=1.1, label="HV")
    axes[1].set_ylabel("position [m]")
    for c in [c for c in traj.columns if c.startswith("gap_")]:
        label = "HV to last AV" if c == "gap_hv_av" else c[4:].replace("_", " to ")
        axes[2].plot(t, traj[c], lw=1.1, label=label)
    axes[2].axhline(delta, color="tab:red", ls="--", lw=0.8, label="Delta")
    axes[2].axhline(0.0, color="k", lw=0.6)
    axes[2].set_ylabel("gap [m]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[0].set_title(title)
    return fig


def parameter_spread(fits, pooled, paper, names):
    """One panel per TF parameter: each driver's value, with the pooled fit and eq. (11) as lines.

    Parameters
    ----------
    fits : dict
        ``{driver: {parameter: value}}``.
    pooled, paper : dict
        ``{parameter: value}``.
    names : sequence of str
    """
    fig, axes = plt.subplots(1, len(names), figsize=(2.2 * len(names), 3.0))
    drivers = sorted(fits)
    for ax, name in zip(axes, names):
        ax.plot(range(len(drivers)), [fits[d][name] for d in drivers], "o", color="tab:blue")
        ax.axhline(pooled[name], color="tab:green", lw=1.0, label="pooled fit")
        ax.axhline(paper[name], color="tab:red", ls="--", lw=1.0, label="eq. (11)")
        ax.set_xticks(range(len(drivers)), drivers, rotation=45, fontsize=8)
        ax.set_title(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("Eq. (1) parameters per driver")
    fig.tight_layout()
    return fig


def driver_population(table, pooled, units):
    """One panel per parameter: the drivers' values (ticks, with a histogram behind when there are many) and the
    pooled fit (line)."""
    cols = list(table.columns)
    fig, axes = plt.subplots(1, len(cols), figsize=(1.9 * len(cols), 3.0), squeeze=False)
    for ax, c in zip(axes[0], cols):
        x = table[c].dropna().to_numpy()
        if len(x) >= 10:
            ax.hist(x, bins="auto", orientation="horizontal", color="tab:blue", alpha=0.35)
        ax.plot([0.0] * len(x), x, "_", color="tab:blue", ms=14, mew=1.5, label="one driver")
        if c in pooled:
            ax.axhline(pooled[c], color="tab:green", lw=1.0, label="pooled fit")
        ax.set_title(f"{c} [{units[c]}]", fontsize=9)
        ax.set_xticks([])
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{len(table)} drivers: their own fits")
    fig.tight_layout()
    return fig


CONTROLLER_COLORS = {"gp_ar1": "tab:purple", "nominal": "tab:blue", "gp": "tab:orange", "csm": "tab:green"}


def _gap_panel(ax, mark, delta, title, xlabel):
    """Delta (dashed) and zero lines drawn by ``mark`` (``ax.axvline`` or ``ax.axhline``), title, label, grid."""
    mark(delta, color="tab:red", ls="--", lw=0.9, label="Delta")
    mark(0.0, color="k", lw=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel)
    ax.grid(alpha=0.3)


def min_gap_histograms(frame, plants, controllers, delta, title):
    """Histogram of the per-rollout minimum HV-AV gap, one panel per plant, one colour per controller."""
    fig, axes = plt.subplots(1, len(plants), figsize=(3.6 * len(plants), 3.2), sharey=True, squeeze=False)
    for ax, plant in zip(axes[0], plants):
        sub = frame[frame.plant == plant]
        lo, hi = min(sub.min_gap.min(), 0.0), max(sub.min_gap.max(), delta) + 0.5
        bins = np.linspace(lo, hi, 31)
        for c in controllers:
            ax.hist(sub[sub.controller == c].min_gap, bins=bins, alpha=0.5, color=CONTROLLER_COLORS.get(c), label=c)
        _gap_panel(ax, ax.axvline, delta, f"plant {plant}", "minimum gap [m]")
    axes[0][0].set_ylabel("rollouts")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def gap_fan(t, fans, delta, title):
    """Fan chart of the HV-AV gap over time: median, 25-75 % and 5-95 % bands per controller.

    ``fans``: ``{controller: (q, rollouts)}`` with ``q`` the 5, 25, 50, 75 and 95 % gap per step (5, steps).
    """
    fig, axes = plt.subplots(1, len(fans), figsize=(3.6 * len(fans), 3.2), sharey=True, squeeze=False)
    for ax, (c, (q, n)) in zip(axes[0], fans.items()):
        color = CONTROLLER_COLORS.get(c, "tab:gray")
        ax.fill_between(t, q[0], q[4], color=color, alpha=0.2, lw=0, label="5-95 %")
        ax.fill_between(t, q[1], q[3], color=color, alpha=0.4, lw=0, label="25-75 %")
        ax.plot(t, q[2], color=color, lw=1.2, label="median")
        _gap_panel(ax, ax.axhline, delta, f"{c} ({n} rollouts)", "time [s]")
    axes[0][0].set_ylabel("HV-AV gap [m]")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def tradeoff(curves, others, title):
    """The p_def sweep: delivered P(step) against p_def, and the minimum-gap 5th percentile against distance.

    ``curves``: ``{controller: {p_def label: summary}}``; ``others``: ``{controller: summary}`` of the main run
    (:func:`pipeline.montecarlo.rollouts.summarise`).  Two panels, one question each: does the chance constraint
    deliver what p_def asks (left, the diagonal is "exactly p_def"), and what safety costs in distance
    (right, labelled by p_def; the other controllers' points are in the legend's text when they would squeeze
    the curves).
    """
    def xy(m, kx, ky):
        x, y = m[kx], m[ky]
        return (x["value"], y["value"], [[x["value"] - x["ci_low"]], [x["ci_high"] - x["value"]]],
                [[y["value"] - y["ci_low"]], [y["ci_high"] - y["value"]]])

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    styles = ["o-", "s--", "^-.", "d:"]
    for n, (name, pts) in enumerate(curves.items()):
        color = CONTROLLER_COLORS.get(name, f"C{n + 3}")
        p = [float(k) for k in pts]
        q = [m["p_step_gap_ok"] for m in pts.values()]
        a1.errorbar(p, [v["value"] for v in q], yerr=[[v["value"] - v["ci_low"] for v in q],
                                                       [v["ci_high"] - v["value"] for v in q]],
                    fmt=styles[n % 4], color=color, ms=4, capsize=2, label=name)
        xs = [xy(m, "distance_av1", "min_gap_p5") for m in pts.values()]
        a2.plot([x[0] for x in xs], [x[1] for x in xs], styles[n % 4], color=color, ms=4, lw=1.0, label=name)
        for k, (x, y, xe, ye) in zip(pts, xs):
            a2.errorbar(x, y, xerr=xe, yerr=ye, fmt="none", color=color, capsize=2, lw=0.8, alpha=0.25)
        # label the two ends of each curve only, on opposite sides for alternate curves
        for j, (k, (x, y, _, _)) in enumerate(((list(pts)[0], xs[0]), (list(pts)[-1], xs[-1]))):
            a2.annotate(f"p_def {k}", (x, y), textcoords="offset points", fontsize=8, color=color,
                        xytext=(-50 if j == 0 else 8, -16 if n % 2 == 0 else 10),
                        arrowprops=dict(arrowstyle="-", color=color, lw=0.6))
    lo = min(float(k) for pts in curves.values() for k in pts)
    a1.plot([lo, 1.0], [lo, 1.0], color="k", lw=0.8, ls="--", label="P(step) = p_def")
    a1.set_xlabel("p_def")
    a1.set_ylabel("delivered P(step) gap >= Delta (95 % CI)")
    a1.set_title("does the chance constraint deliver p_def?", fontsize=9)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    gx = [x for pts in curves.values() for m in pts.values() for x in (m["distance_av1"]["ci_low"], m["distance_av1"]["ci_high"])]
    gy = [y for pts in curves.values() for m in pts.values() for y in (m["min_gap_p5"]["ci_low"], m["min_gap_p5"]["ci_high"])]
    notes = []
    for c, m in others.items():
        x, y, xe, ye = xy(m, "distance_av1", "min_gap_p5")
        inside = min(gx) - 5 <= x <= max(gx) + 5 and min(gy) - 5 <= y <= max(gy) + 5
        if inside:
            a2.errorbar(x, y, xerr=xe, yerr=ye, fmt="s", color=CONTROLLER_COLORS.get(c, "k"), ms=5, capsize=2, label=c,
                        alpha=0.8, elinewidth=0.6)
        else:
            notes.append(f"{c}: {x:.0f} m, p5 {y:.1f} m")
    a2.set_xlabel("distance travelled by AV1 [m] (mean, 95 % CI)")
    a2.set_ylabel("minimum HV-AV gap, 5th percentile [m]")
    a2.set_title("safety against distance (labels: p_def)" + (" -- off scale: " + "; ".join(notes) if notes else ""),
                 fontsize=8)
    a2.grid(alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def calibration(per, p_def):
    """Predicted against realised HV position over the horizon: the share of realised positions beyond the
    chance constraint's bound (mean + phi^-1(p_def) sd) per stage, one panel per scenario and plant."""
    panels = [(s, p, cs) for s, ps in per.items() for p, cs in ps.items()]
    cols = min(4, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), sharey=True, squeeze=False)
    for ax, (s, p, cs) in zip(axes.ravel(), panels):
        for n, (name, c) in enumerate(cs.items()):
            i = np.arange(1, len(c["exceedance"]) + 1)
            ax.plot(i, c["exceedance"], ["o-", "s--", "^-.", "d:"][n % 4], ms=3, lw=1.0,
                    color=CONTROLLER_COLORS.get(name, f"C{n + 3}"), label=name)
        ax.axhline(1.0 - p_def, color="k", ls="--", lw=0.8, label="1 - p_def")
        ax.set_title(f"{s}, plant {p}", fontsize=8)
        ax.set_xlabel("horizon stage i")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    axes[0][0].set_ylabel("P(HV beyond mean + z sd)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("calibration of the predicted HV position: realised exceedance of the chance constraint's bound",
                 fontsize=9)
    fig.tight_layout()
    return fig


def notice(text):
    """A figure that only says ``text`` (an output whose input was not available)."""
    fig, ax = plt.subplots(figsize=(6, 1.6))
    ax.axis("off")
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=10)
    return fig


def replay_differences(diffs, tolerance, title):
    """Per-step |first control - recorded control| of each profile (log scale), with the tolerance."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, d in diffs.items():
        inside = int((d <= tolerance).sum())
        ax.semilogy(np.arange(len(d)), np.maximum(d, 1e-12), lw=1.0, label=f"{name}: {inside}/{len(d)} within")
    ax.axhline(tolerance, color="k", ls="--", lw=0.8, label=f"{tolerance} m/s^2")
    ax.set_xlabel("step k")
    ax.set_ylabel("|difference| [m/s^2]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
