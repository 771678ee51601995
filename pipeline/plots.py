"""Figures written by the stages (matplotlib, no display)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save(fig, path):
    """Save a figure as PNG (to a path from :class:`pipeline.atomic.Staged`) and close it."""
    fig.savefig(path, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def velocity_traces(time, measured, models, title, band=None):
    """Measured HV velocity against model predictions, optionally with a +/-2 sigma band.

    Parameters
    ----------
    time, measured : array_like
    models : dict
        ``{label: prediction}``.
    band : tuple, optional
        ``(center, two_sigma, label)`` drawn as a shaded band.
    """
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(time, measured, color="k", lw=1.2, label="measured HV")
    if band is not None:
        center, half, label = band
        ax.fill_between(time, center - half, center + half, color="tab:orange", alpha=0.25, lw=0, label=label)
    for (label, pred), color in zip(models.items(), ("tab:blue", "tab:orange", "tab:green", "tab:red")):
        ax.plot(time, pred, lw=1.0, color=color, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("HV velocity [m/s]")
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


CONTROLLER_COLORS = {"nominal": "tab:blue", "gp": "tab:orange", "csm": "tab:green"}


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


def tradeoff(gp, others, title):
    """Minimum-gap 5th percentile against distance travelled: GP-MPC over p_def, nominal and CSM points.

    ``gp``: ``{p_def label: summary}``; ``others``: ``{controller: summary}`` (:func:`pipeline.mpc.montecarlo.summarise`).
    """
    def xy(m):
        x, y = m["distance_av1"], m["min_gap_p5"]
        return (x["value"], y["value"], [[x["value"] - x["ci_low"]], [x["ci_high"] - x["value"]]],
                [[y["value"] - y["ci_low"]], [y["ci_high"] - y["value"]]])

    fig, ax = plt.subplots(figsize=(6, 4))
    pts = [xy(m) for m in gp.values()]
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=CONTROLLER_COLORS["gp"], lw=1.0)
    for label, (x, y, xe, ye) in zip(gp, pts):
        ax.errorbar(x, y, xerr=xe, yerr=ye, fmt="o", color=CONTROLLER_COLORS["gp"], ms=4, capsize=2)
        ax.annotate(f"p_def {label}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for c, m in others.items():
        x, y, xe, ye = xy(m)
        ax.errorbar(x, y, xerr=xe, yerr=ye, fmt="s", color=CONTROLLER_COLORS.get(c, "k"), ms=5, capsize=2, label=c)
    ax.plot([], [], "o-", color=CONTROLLER_COLORS["gp"], label="GP-MPC")
    ax.set_xlabel("distance travelled by AV1 [m] (mean, 95 % CI)")
    ax.set_ylabel("minimum HV-AV gap, 5th percentile [m]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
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
