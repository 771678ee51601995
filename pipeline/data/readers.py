"""Readers for driver logs: the simulator MAT layout and tidy CSV/Parquet.

Every reader returns :class:`RawRun` objects in SI units with the toolkit's
column names (:data:`TIDY_SIGNALS`); structural problems raise
:class:`~pipeline.common.errors.DataError` naming the file and the run.
"""

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.common.errors import DataError

#: G1 simulator layout, 0-based column -> tidy name (see shared data README).
MAT_COLUMNS = {
    0: "time",
    1: "v_lead_av", 2: "a_lead_av", 3: "p_lead_av",
    4: "v_leader", 5: "a_leader", 6: "p_leader",
    7: "v_follower", 8: "a_follower", 9: "p_follower",
    10: "pedal",
}
MAT_RUN = re.compile(r"^logdata(?P<scenario>\d+)_(?P<driver>\w+)$")

REQUIRED = ("time", "v_leader", "v_follower")
OPTIONAL = ("a_leader", "p_leader", "a_follower", "p_follower", "v_lead_av", "a_lead_av", "p_lead_av", "pedal")
TIDY_SIGNALS = REQUIRED + OPTIONAL

#: velocity unit -> (velocity, acceleration, position) factors to SI.  With ft/s
#: the whole log is taken to be in feet; with km/h only velocities are converted.
UNITS = {
    "m/s": (1.0, 1.0, 1.0),
    "km/h": (1.0 / 3.6, 1.0, 1.0),
    "ft/s": (0.3048, 0.3048, 0.3048),
}


@dataclass
class RawRun:
    """One run as read, before validation and resampling (SI units)."""

    run_id: str
    driver: str
    scenario: str
    source: str
    frame: pd.DataFrame = field(repr=False)
    split: str = None  # a split fixed by the source entry (add-dataset), else the dataset's lists decide


def _to_si(frame, units, path):
    if units not in UNITS:
        raise DataError(path, f"unknown units {units!r}; use one of {', '.join(UNITS)}")
    fv, fa, fp = UNITS[units]
    for col in frame.columns:
        if col.startswith("v_"):
            frame[col] = frame[col] * fv
        elif col.startswith("a_"):
            frame[col] = frame[col] * fa
        elif col.startswith("p_"):
            frame[col] = frame[col] * fp
    return frame


def _check_nonempty(path):
    path = Path(path)
    if not path.exists():
        raise DataError(path, "file not found")
    if path.is_dir():
        raise DataError(path, "is a directory, expected a driver-log file")
    if path.stat().st_size == 0:
        raise DataError(path, "empty file")


def read_mat(path, units="m/s"):
    """Read every ``logdata{S}_{D}`` variable of a simulator MAT file.

    Variables that are not runs (e.g. ``ans``) are ignored.

    Parameters
    ----------
    path : str or Path
    units : str
        Velocity unit of the file (see :data:`UNITS`).

    Returns
    -------
    list of RawRun
    """
    import scipy.io

    _check_nonempty(path)
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises several types for bad or truncated files
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(path, f"not a readable MAT file ({reason})") from None
    runs = []
    for name in sorted(k for k in mat if not k.startswith("__")):
        m = MAT_RUN.match(name)
        if not m:
            continue
        arr = mat[name]
        if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu":
            raise DataError(path, "non-numeric values", run=name)
        if arr.ndim != 2 or arr.shape[1] != len(MAT_COLUMNS):
            shape = "x".join(map(str, arr.shape))
            raise DataError(path, f"has shape {shape}, expected N x {len(MAT_COLUMNS)} columns", run=name)
        frame = pd.DataFrame(arr.astype(float), columns=[MAT_COLUMNS[i] for i in range(arr.shape[1])])
        runs.append(RawRun(run_id=name, driver=m["driver"], scenario=m["scenario"], source=str(path),
                           frame=_to_si(frame, units, path)))
    if not runs:
        raise DataError(path, "no run variables (expected names like logdata1_RZ)")
    return runs


def read_table(path, driver=None, scenario=None, run=None, columns=None, units="m/s"):
    """Read one run from a tidy CSV or Parquet file.

    Parameters
    ----------
    path : str or Path
        ``.csv`` or ``.parquet``.
    driver, scenario, run : str, optional
        Metadata of the run; ``run`` defaults to the file stem, ``driver`` to the
        run id, ``scenario`` to ``"0"``.
    columns : dict, optional
        ``{tidy_name: column_in_file}`` for columns whose names differ from
        :data:`TIDY_SIGNALS`; e.g. ``{"time": "t", "v_follower": "speed"}``.
    units : str
        Velocity unit of the file (see :data:`UNITS`).

    Returns
    -------
    list of RawRun
        A one-element list.
    """
    path = Path(path)
    _check_nonempty(path)
    run_id = str(run) if run else path.stem
    try:
        if path.suffix.lower() == ".parquet":
            df = pd.read_parquet(path)
        else:
            df = pd.read_csv(path)
    except Exception as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DataError(path, f"not a readable {path.suffix.lstrip('.') or 'table'} file ({reason})", run=run_id) from None
    mapping = {name: name for name in TIDY_SIGNALS}
    mapping.update(columns or {})
    unknown = set(mapping) - set(TIDY_SIGNALS)
    if unknown:
        raise DataError(path, f"column mapping names unknown signals {sorted(unknown)}; known: {', '.join(TIDY_SIGNALS)}", run=run_id)
    out = {}
    for name in TIDY_SIGNALS:
        col = mapping[name]
        if col not in df.columns:
            if name in REQUIRED:
                via = f" (mapped from {col!r})" if col != name else ""
                raise DataError(path, f"missing column {name!r}{via}; columns are {', '.join(map(str, df.columns))}", run=run_id)
            continue
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() & df[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise DataError(path, f"non-numeric value {df[col].iloc[i]!r} in column {col!r} at row {i + 1}", run=run_id)
        out[name] = values.astype(float)
    frame = _to_si(pd.DataFrame(out), units, path)
    return [RawRun(run_id=run_id, driver=str(driver) if driver else run_id,
                   scenario=str(scenario) if scenario is not None else "0", source=str(path), frame=frame)]


def read_source(spec):
    """Read the runs of one configured source (a ``data.datasets.*.sources`` entry).

    Parameters
    ----------
    spec : dict
        ``path`` plus, for tables, optional ``driver``, ``scenario``, ``run``,
        ``columns``, and for any format ``units``.  (A folder of car-following pairs,
        ``format: pairs``, is read by :func:`pipeline.data.pairs.read_pairs`; :func:`pipeline.data.tidy.read_all`
        reads both.)
    """
    path = Path(spec["path"])
    units = spec.get("units", "m/s")
    suffix = path.suffix.lower()
    if suffix == ".mat":
        runs = read_mat(path, units=units)
    elif suffix in (".csv", ".parquet"):
        runs = read_table(path, driver=spec.get("driver"), scenario=spec.get("scenario"),
                          run=spec.get("run"), columns=spec.get("columns"), units=units)
    else:
        raise DataError(path, f"unsupported file type {suffix!r}; use .mat, .csv or .parquet")
    for run in runs:
        run.split = spec.get("split")
    return runs
