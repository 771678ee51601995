"""Car-following pairs: a folder of one-follower-one-leader logs and its manifest, as runs of the study.

The layout is the one of the NGSIM I-80 benchmark (docs/ngsim.md): ``manifest.csv`` with one row per pair
(``path``, ``split``, ``follower``, ``units`` and, optionally, ``src`` for the recording the pair came from),
and per pair a CSV with the columns ``t, x_follower, v_follower, a_follower, x_leader, v_leader, a_leader,
leader_length`` (``spacing`` and ``dv`` may be there too; ``spacing`` is checked, never read).

Each pair becomes one run of its own driver (``<src>_f<follower>``; a follower id is unique only within a
recording), with the split the manifest gives it.  Every length is converted by the manifest's unit:
positions, velocities, accelerations and the leader's length.  The leader's position is stored as its *rear*,
``x_leader - leader_length``, so that the study's gap ``p_leader - p_follower`` is the net gap,
bumper to bumper, as the platoon's gap of point vehicles is.
"""

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.common.errors import DataError
from pipeline.data.readers import RawRun

log = logging.getLogger(__name__)

MANIFEST = "manifest.csv"
#: a length unit of the manifest -> metres
LENGTH_UNITS = {"ft": 0.3048, "m": 1.0}
COLUMNS = ("t", "x_follower", "v_follower", "a_follower", "x_leader", "v_leader", "a_leader", "leader_length")
POSITIONS = ("x_follower", "x_leader", "leader_length")
REQUIRED = ("t", "v_follower", "v_leader")
MANIFEST_COLUMNS = ("path", "split", "follower")
#: the refusals of a wrong unit: no car on these roads drives this fast (m/s) ...
MAX_SPEED = 80.0
#: ... and no real pair has its net gap negative in more than this share of its rows
MAX_NEGATIVE_GAP_SHARE = 0.5
#: velocities and positions agree in unit when the positions' rate over the logged velocity is within this factor
RATE_AGREEMENT = 1.25
#: the ``spacing`` column may differ from ``x_leader - x_follower - leader_length`` by this much (file units)
SPACING_TOLERANCE = 1e-3


def is_pairs(spec):
    """Whether a ``data.datasets.*.sources`` entry is a pair folder (``format: pairs``, or a folder)."""
    return spec.get("format") == "pairs" or Path(spec["path"]).is_dir()


def read_manifest(folder):
    """The pair folder's manifest as a DataFrame; a missing file or column is a :class:`DataError`."""
    path = Path(folder) / MANIFEST
    if not Path(folder).is_dir():
        raise DataError(folder, "not a folder of car-following pairs (expected a folder with manifest.csv)")
    if not path.is_file():
        raise DataError(path, "file not found: a pair folder needs its manifest")
    try:
        man = pd.read_csv(path)
    except Exception as exc:   # pandas raises several types for a bad CSV
        raise DataError(path, f"not a readable CSV ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    missing = [c for c in MANIFEST_COLUMNS if c not in man.columns]
    if missing:
        raise DataError(path, f"missing column(s) {', '.join(missing)}; columns are {', '.join(map(str, man.columns))}")
    bad = sorted(set(man["split"].astype(str)) - {"train", "test"})
    if bad:
        raise DataError(path, f"split must be train or test, not {', '.join(bad)}")
    return man


def driver_name(row):
    """``<recording>_f<follower>``: the recording's period (``0400pm-0415pm``) when the manifest names it."""
    src = str(row["src"]) if "src" in row and pd.notna(row["src"]) else ""
    period = src.rsplit("trajectories-", 1)[-1] if src else ""
    return f"{period}_f{int(row['follower'])}" if period else f"f{int(row['follower'])}"


def read_pair(path, units, run_id, driver, split):
    """One pair file as a :class:`RawRun` in SI units (see the module doc); refusals name the file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file not found (named in the manifest)", run=run_id)
    if units not in LENGTH_UNITS:
        raise DataError(path, f"unknown units {units!r}; use one of {', '.join(LENGTH_UNITS)}", run=run_id)
    try:
        df = pd.read_csv(path)
    except Exception as exc:
        raise DataError(path, f"not a readable CSV ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                        run=run_id) from None
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise DataError(path, f"missing column(s) {', '.join(missing)}; columns are {', '.join(map(str, df.columns))}",
                        run=run_id)
    raw = {}
    for c in COLUMNS:
        if c in df.columns:
            x = pd.to_numeric(df[c], errors="coerce")
            bad = x.isna() & df[c].notna()
            if bad.any():
                i = int(np.flatnonzero(bad.to_numpy())[0])
                raise DataError(path, f"non-numeric value {df[c].iloc[i]!r} in column {c!r} at row {i + 1}", run=run_id)
            raw[c] = x.to_numpy(dtype=float)
    f = LENGTH_UNITS[units]
    frame = pd.DataFrame({"time": raw["t"]})
    for c in ("v_leader", "a_leader", "v_follower", "a_follower"):
        if c in raw:
            frame[c] = raw[c] * f
    with np.errstate(invalid="ignore"):
        speed = float(np.nanmedian(frame["v_follower"]))
    if speed > MAX_SPEED:
        raise DataError(path, f"median speed {speed:.0f} m/s with units {units!r}: the file is not in {units}",
                        run=run_id)
    positions = all(c in raw and np.isfinite(raw[c]).all() for c in POSITIONS)
    if not positions:
        log.warning("%s: %s: no complete positions (x_follower, x_leader, leader_length): velocity only", path, run_id)
        return RawRun(run_id=run_id, driver=driver, scenario="0", source=str(path), frame=frame, split=split)
    gap = raw["x_leader"] - raw["x_follower"] - raw["leader_length"]
    if "spacing" in df.columns:
        err = np.nanmax(np.abs(pd.to_numeric(df["spacing"], errors="coerce").to_numpy(dtype=float) - gap))
        if not err <= SPACING_TOLERANCE * max(1.0, float(np.nanmax(np.abs(gap)))):
            raise DataError(path, f"column 'spacing' differs from x_leader - x_follower - leader_length by up to "
                                  f"{err:.3g} {units}: positions and length in different units?", run=run_id)
    negative = float(np.mean(gap < 0))
    if negative > MAX_NEGATIVE_GAP_SHARE:
        raise DataError(path, f"the net gap x_leader - x_follower - leader_length is negative in {negative:.0%} of the "
                              "rows: positions or leader_length in a wrong unit, or leader and follower swapped",
                        run=run_id)
    check_rate(path, run_id, raw["t"], raw["x_follower"], raw["v_follower"])
    frame["p_leader"] = (raw["x_leader"] - raw["leader_length"]) * f
    frame["p_follower"] = raw["x_follower"] * f
    return RawRun(run_id=run_id, driver=driver, scenario="0", source=str(path), frame=frame, split=split)


def check_rate(path, run_id, t, x, v):
    """Refuse a pair whose positions and velocities are in different units: the median of the positions' rate
    over the logged velocity (where the car moves) is off 1 by more than :data:`RATE_AGREEMENT`."""
    dx = np.diff(x) / np.diff(t)
    vm = 0.5 * (v[1:] + v[:-1])
    moving = np.isfinite(dx) & np.isfinite(vm) & (vm > 0.1 * max(float(np.nanmax(vm)), 1e-9))
    if moving.sum() < 10:
        return
    ratio = float(np.median(dx[moving] / vm[moving]))
    if not 1.0 / RATE_AGREEMENT <= ratio <= RATE_AGREEMENT:
        raise DataError(path, f"the follower's positions change {ratio:.2f} times as fast as its logged velocity: "
                              "positions and velocities in different units", run=run_id)


def read_pairs(folder, units=None, manifest=None):
    """Every pair of the folder's manifest, in the manifest's order (list of :class:`RawRun`).

    Parameters
    ----------
    folder : str or Path
    units : str, optional
        The files' length unit (:data:`LENGTH_UNITS`); default: the manifest's ``units`` column, else ``ft``.
    manifest : DataFrame, optional
        Rows of the folder's manifest to read (default: all of :func:`read_manifest`).
    """
    folder = Path(folder)
    man = read_manifest(folder) if manifest is None else manifest
    runs, seen = [], {}
    for _, row in man.iterrows():
        rel = Path(str(row["path"]))
        run_id = rel.stem
        driver = driver_name(row)
        if driver in seen:
            raise DataError(folder / MANIFEST, f"pairs {seen[driver]} and {run_id} have the same follower {driver}; "
                                               "a pair's follower is its own driver")
        seen[driver] = run_id
        u = units or (str(row["units"]) if "units" in man.columns and pd.notna(row["units"]) else "ft")
        runs.append(read_pair(folder / rel, u, run_id, driver, str(row["split"])))
    if not runs:
        raise DataError(folder / MANIFEST, "no pairs listed")
    return runs


def read_published(folder):
    """The published calibrations beside a pair folder (``published/summary_<model>.json`` and
    ``published/test_per_pair_<model>.csv``), or ``{}`` when there are none.

    Returns
    -------
    dict
        ``{model: {"theta": {objective: params}, "test_aggregate": {objective: figures},
        "per_pair": {objective: {pair: spacing RMSE}}, "per_pair_speed": {...}}}``, SI units as published.
    """
    import json

    pub = Path(folder) / "published"
    out = {}
    for path in sorted(pub.glob("summary_*.json")) if pub.is_dir() else []:
        model = path.stem[len("summary_"):]
        try:
            d = json.loads(path.read_text())
            entry = {"theta": d["theta"], "test_aggregate": d["test_aggregate"], "per_pair": {}, "per_pair_speed": {}}
        except (ValueError, KeyError) as e:
            raise DataError(path, f"not a published summary (needs theta and test_aggregate: {e})") from None
        rows = pub / f"test_per_pair_{model}.csv"
        if rows.is_file():
            t = pd.read_csv(rows)
            for obj, g in t.groupby("objective"):
                entry["per_pair"][obj] = dict(zip(g["pair"], g["spacing_rmse"].astype(float)))
                entry["per_pair_speed"][obj] = dict(zip(g["pair"], g["speed_rmse"].astype(float)))
        out[model] = entry
    return out
