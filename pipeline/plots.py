"""Figures written by the stages (matplotlib, no display)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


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
