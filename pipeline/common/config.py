"""Reading params.yaml and the fixed output locations of the pipeline."""

from pathlib import Path

import yaml

from pipeline.common.errors import PipelineError

PARAMS_FILE = Path("params.yaml")
MANIFEST = Path("data_raw/manifest.yaml")

REPORTS = Path("reports")
BENCHMARKS = Path("reports/benchmarks")
BENCH_REPORT = Path("reports/benchmarks.md")
RUNS = Path("data_processed/runs.parquet")
AVERAGES = Path("data_processed/averages.parquet")
DATA_QUALITY = Path("reports/data_quality.json")
TF_JSON = Path("models/transfer_function.json")
ARX_JSON = Path("models/arx.json")
SPACING_JSON = Path("models/spacing.json")
SPACING_METRICS = Path("reports/metrics/spacing.json")
SPACING_FIGURE = Path("reports/figures/spacing/free_run_gap.png")
CAR_FOLLOWING_JSON = Path("models/car_following.json")
CAR_FOLLOWING_PLANTS = Path("models/car_following_plants")
CAR_FOLLOWING_METRICS = Path("reports/metrics/car_following.json")
CAR_FOLLOWING_FIGURE = Path("reports/figures/car_following/test_pair_gap.png")
IDENTIFY_METRICS = Path("reports/metrics/identify.json")
FIGURES = Path("reports/figures")
DISCREPANCY = Path("data_processed/discrepancy.parquet")
MODELS = Path("models")
GP_MODELS = Path("models/gp")
GP_METRICS_DIR = Path("reports/metrics/gp")
GP_METRICS = Path("reports/metrics/gp.json")
BENCH_GP_METRICS = Path("reports/metrics/bench_gp.json")
MPC_RUNS = Path("reports/mpc")
MPC_METRICS = Path("reports/metrics/mpc.json")
BENCH_MPC = Path("reports/metrics/bench_mpc.json")
MONTECARLO = Path("reports/montecarlo")
MONTECARLO_METRICS = Path("reports/metrics/montecarlo.json")
PLANT_METRICS = Path("reports/metrics/plant_models.json")
MONTECARLO_SWEEP_METRICS = Path("reports/metrics/montecarlo_sweep.json")
MONTECARLO_SWEEP_ROWS = Path("reports/montecarlo_sweep/rollouts.parquet")
MONTECARLO_PROFILES_ROWS = Path("reports/montecarlo_profiles/rollouts.parquet")
BENCH_MONTECARLO = Path("reports/metrics/bench_montecarlo.json")
BENCH_SCALE = Path("reports/metrics/bench_scale.json")
REPLAY_METRICS = Path("reports/metrics/replay.json")
MPC_PROFILES_METRICS = Path("reports/metrics/mpc_profiles.json")
MONTECARLO_PROFILES_METRICS = Path("reports/metrics/montecarlo_profiles.json")


def load_params(path=PARAMS_FILE):
    """The whole params file as a dict."""
    path = Path(path)
    if not path.exists():
        raise PipelineError(f"{path}: not found; run the command from the repository root")
    try:
        return yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise PipelineError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None


def section(params, *keys):
    """``params[k1][k2]...`` with a clear error when a key is missing."""
    node = params
    for i, k in enumerate(keys):
        if not isinstance(node, dict) or k not in node:
            raise PipelineError(f"{PARAMS_FILE}: missing key {'.'.join(map(str, keys[: i + 1]))}")
        node = node[k]
    return node


def refuse_unknown(mapping, allowed, where):
    """A one-line error naming ``where`` (a params section) for the keys of ``mapping`` not in ``allowed``: the
    one check of every settings record's keys, so that a misspelt key is refused, not read as its default."""
    unknown = sorted(map(str, set(mapping) - set(allowed)))
    if unknown:
        raise PipelineError(f"{PARAMS_FILE}: {where}: unknown key(s) {', '.join(unknown)}; use "
                            f"{', '.join(sorted(map(str, allowed)))}")


def load_manifest(path=MANIFEST):
    """``{dataset name: [source entries]}`` added by ``add-dataset`` (empty when there is none)."""
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise PipelineError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    return data.get("datasets", {}) or {}


def dataset(params):
    """The selected dataset entry of ``data.datasets``, with its name under ``name``.

    Sources recorded for it in ``data_raw/manifest.yaml`` (by ``add-dataset``) are appended.
    """
    name = section(params, "data", "dataset")
    sets = section(params, "data", "datasets")
    if name not in sets:
        raise PipelineError(f"{PARAMS_FILE}: data.dataset = {name!r} is not one of {', '.join(sets)}")
    ds = {"name": name, **sets[name]}
    ds["sources"] = list(ds.get("sources", [])) + list(load_manifest().get(name, []))
    return ds
