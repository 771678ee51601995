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
