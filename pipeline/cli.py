"""Command line: ``python -m pipeline <command>`` (one command per DVC stage, one module each, plus tools).

Every problem with the input is reported on one line (``PATH: RUN: problem``)
with exit code 1 and no traceback; ``--verbose`` adds the traceback.  A command
stopped by Ctrl-C (SIGINT) or by ``kill`` (SIGTERM) unwinds the same way: its
worker processes are stopped and its staged outputs discarded, and it exits with
130 or 143.
"""

import argparse
import contextlib
import importlib
import logging
import os
import signal
import sys
import threading
import time

from pipeline.common import config
from pipeline.common import progress
from pipeline.common.errors import PipelineError

log = logging.getLogger("pipeline")


HELP = {
    "ingest": "read, validate and resample the configured driver logs -> data_processed/runs.parquet",
    "average": "per-scenario and pooled average traces -> data_processed/averages.parquet",
    "identify": "fit the delayed 2nd-order TF (eq. 1) -> models/transfer_function.json",
    "identify_spacing": "does the human answer to the gap? the spacing response -> models/spacing.json",
    "car_following": "the human models (spacing model, eq. 1, IDM, Gipps, OVM) calibrated on the train pairs and "
                     "free-run on the test pairs, beside published calibrations -> reports/metrics/car_following.json",
    "discretise": "Pade + ZOH to the ARX model (eq. 2-3) -> models/arx.json",
    "evaluate_arx": "open-loop ARX RMSE per run -> reports/metrics/identify.json",
    "discrepancy": "GP discrepancy datasets (eq. 9-10) -> data_processed/discrepancy.parquet",
    "train_gp": "train, export, evaluate and track one GP variant -> models/gp/VARIANT/",
    "gp_metrics": "gather the GP variants' metrics -> reports/metrics/gp.json",
    "bench_gp": "the exact GP by dense Cholesky and by conjugate gradients: time, memory, RMSE, hyperparameters -> "
                "reports/metrics/bench_gp.json",
    "mpc": "one closed-loop run (scenario x controller) -> reports/mpc/",
    "mpc_metrics": "gather the closed-loop runs beside the paper's Tables 1-3 -> reports/metrics/mpc.json",
    "bench_mpc": "per-step controller wall time vs the published code's formulation -> reports/metrics/bench_mpc.json",
    "plant_models": "HV models of the Monte-Carlo mismatch plants (fitted TF, leave one driver out) -> models/plants/",
    "population": "the drivers' fitted parameters as a distribution -> reports/metrics/population.json",
    "montecarlo": "seeded closed-loop rollouts against stochastic and mismatched HVs -> reports/metrics/montecarlo.json",
    "montecarlo_sweep": "GP-MPC over montecarlo.sweep.p_def: the safety-efficiency trade-off -> "
                        "reports/metrics/montecarlo_sweep.json",
    "bench_montecarlo": "rollouts per second with 1 and 2 workers -> reports/metrics/bench_montecarlo.json",
    "bench_scale": "one configuration of many rollouts, streamed: wall time and peak memory -> "
                   "reports/metrics/bench_scale.json",
    "replay": "the published nominal run step by step: controls against the recorded ones -> reports/metrics/replay.json",
    "mpc_profiles": "Tables 1-3 under the printed, published-code and like-for-like profiles, and the attribution "
                    "ladder -> reports/metrics/mpc_profiles.json",
    "montecarlo_profiles": "Monte Carlo of the like-for-like costs and of the published tightening units -> "
                           "reports/metrics/montecarlo_profiles.json",
    "report": "reports/report.md from the metrics and figures, beside the paper's numbers",
    "bench_report": "reports/benchmarks.md: every wall time and benchmark figure, from the benchmark metrics",
}

#: every stage command's module: ``pipeline.stages.<name>`` (dvc-deps derives it from the name the same way)
STAGES = {name: f"pipeline.stages.{name}" for name in HELP}


def parse_mapping(text):
    """``"time=t,v_follower=speed"`` -> ``{"time": "t", "v_follower": "speed"}``."""
    if not text:
        return None
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise PipelineError(f"--columns: {item!r} is not NAME=COLUMN (e.g. time=t,v_follower=speed)")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def verbosity(default):
    """``-v``/``-q``, accepted before and after the command (after it, they default to "not given")."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_mutually_exclusive_group()
    g.add_argument("-v", "--verbose", action="store_true", default=default,
                   help="debug logging and tracebacks on errors")
    g.add_argument("-q", "--quiet", action="store_true", default=default, help="no progress bars, warnings only")
    return p


def build_parser():
    p = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__.splitlines()[0],
                                parents=[verbosity(False)])
    common = verbosity(argparse.SUPPRESS)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_parser = sub.add_parser

    def add(name, **kw):
        return add_parser(name, parents=[common], **kw)

    sub.add_parser = add
    for name in STAGES:
        sp = sub.add_parser(name, help=HELP[name], aliases=[name.replace("_", "-")] if "_" in name else [])
        if name == "train_gp":
            sp.add_argument("--variant", required=True, choices=["exact", "sparse", "svgp"])
        if name == "mpc":
            sp.add_argument("--scenario", required=True, help="a name under mpc.scenarios in params.yaml")
            sp.add_argument("--controller", required=True, choices=["nominal", "gp", "csm"])
        if name == "bench_scale":
            sp.add_argument("--rollouts", type=int, help="rollouts (default montecarlo.bench.scale.rollouts)")
    v = sub.add_parser("validate", help="check driver-log files; one summary line per run")
    v.add_argument("paths", nargs="+", metavar="PATH")
    v.add_argument("--driver", help="driver name for a CSV/Parquet log (default: file stem)")
    v.add_argument("--scenario", help="scenario label for a CSV/Parquet log")
    v.add_argument("--columns", help="column mapping NAME=COLUMN,... (names: time, v_leader, v_follower, ...)")
    v.add_argument("--units", default="m/s", choices=["m/s", "km/h", "ft/s"], help="velocity unit of the file")
    f = sub.add_parser("fetch-paper-data", help="place the paper's G1.mat in data_raw/ (sha256-checked) and select it")
    f.add_argument("--from", dest="source", metavar="PATH", help="copy from PATH instead of downloading")
    f = sub.add_parser("fetch-reference", help="place the published nominal braking run in data_raw/reference/ "
                                               "(sha256-checked) for the replay stage")
    f.add_argument("--from", dest="source", metavar="PATH", help="copy from PATH instead of downloading")
    m = sub.add_parser("make-default-data", help="rewrite data_raw/default_drivers.mat with the driver simulator")
    m.add_argument("--large", action="store_true", help="write the large study set (simulator.large: 100 drivers) "
                                                        "to data_raw/large_drivers.mat instead")
    a = sub.add_parser("add-dataset", help="validate a driver log, copy it into data_raw/ and record it for ingest")
    a.add_argument("path", metavar="PATH")
    a.add_argument("--driver", required=True, help="driver name")
    a.add_argument("--scenario", help="scenario label (CSV/Parquet)")
    a.add_argument("--split", choices=["train", "test"], help="force the split of its runs (default: train)")
    a.add_argument("--columns", help="column mapping NAME=COLUMN,... (names: time, v_leader, v_follower, ...)")
    a.add_argument("--units", default="m/s", choices=["m/s", "km/h", "ft/s"], help="velocity unit of the file")
    ip = sub.add_parser("import-pairs", help="validate a folder of car-following pairs (e.g. NGSIM I-80) and its "
                                             "manifest, copy it into data_raw/ and select it")
    ip.add_argument("path", metavar="PATH", help="the folder (manifest.csv, the pair files, published/)")
    ip.add_argument("--dataset", default="ngsim", help="the data.datasets entry to import into (default ngsim)")
    ip.add_argument("--pairs", type=int, help="keep the manifest's first N pairs, train and test in proportion")
    u = sub.add_parser("ui", help="start the MLflow UI on this repository's store and print the links to the runs")
    u.add_argument("--host", default="127.0.0.1")
    u.add_argument("--port", type=int, default=5000)
    u.add_argument("--print-urls", action="store_true", help="only print the links (for a UI already running)")
    b = sub.add_parser("bench-repro", help="run what `dvc repro` would run, stage by stage, and record each "
                                           "stage's wall time and peak memory")
    b.add_argument("--output", default=None, metavar="PATH",
                   help="JSON record (default reports/benchmarks/repro_<dataset>.json)")
    b.add_argument("--stage", action="append", dest="stages", metavar="NAME",
                   help="measure only this stage (repeatable; its inputs must exist), e.g. --stage plant_models")
    d = sub.add_parser("dvc-deps", help="write each stage's code deps in dvc.yaml from its import closure")
    d.add_argument("--check", action="store_true", help="write nothing; fail when dvc.yaml's code deps are stale")
    return p


def run(args):
    if args.command == "validate":
        try:
            params = config.load_params()
        except PipelineError:
            params = None
        return importlib.import_module("pipeline.commands.validate").main(
            args.paths, params, driver=args.driver, scenario=args.scenario, columns=parse_mapping(args.columns),
            units=args.units)
    if args.command == "fetch-paper-data":
        fetch = importlib.import_module("pipeline.commands.fetch")

        target, origin = fetch.main(args.source)
        print(f"{target}: verified sha256 {fetch.SHA256[:12]}... from {origin}; params.yaml now selects data.dataset = g1")
        return 0
    if args.command == "fetch-reference":
        fetch = importlib.import_module("pipeline.commands.fetch")
        target, origin = fetch.main_reference(args.source)
        print(f"{target}: verified sha256 {fetch.REFERENCE_SHA256[:12]}... from {origin}; `dvc repro replay` uses it")
        return 0
    if args.command == "dvc-deps":
        importlib.import_module("pipeline.devtools.dvc_deps").main(check=args.check)
        return 0
    params = config.load_params()
    if args.command == "ui":
        return importlib.import_module("pipeline.tracking.ui").main(config.section(params, "gp", "experiment"), host=args.host,
                                                           port=args.port, print_only=args.print_urls)
    if args.command == "add-dataset":
        add_dataset = importlib.import_module("pipeline.commands.add_dataset")

        target, runs, stages = add_dataset.main(params, args.path, args.driver, scenario=args.scenario, split=args.split,
                                                columns=parse_mapping(args.columns), units=args.units)
        print(f"added {target} (runs: {', '.join(runs)}) to dataset {config.dataset(params)['name']!r} "
              f"in {config.MANIFEST}")
        if isinstance(stages, str):
            print(f"`dvc repro` will rerun the stages that read the data; {stages}: run `dvc status` to see them")
        else:
            print("`dvc repro` will rerun: " + (", ".join(stages) if stages else "nothing"))
        return 0
    if args.command == "import-pairs":
        target, n_train, n_test = importlib.import_module("pipeline.commands.import_pairs").main(
            params, args.path, name=args.dataset, pairs=args.pairs)
        print(f"{target}: {n_train} train and {n_test} test pairs from {args.path}; params.yaml now selects "
              f"data.dataset = {args.dataset}")
        return 0
    if args.command == "bench-repro":
        bench = importlib.import_module("pipeline.bench.repro")
        out = args.output or f"reports/benchmarks/repro_{config.dataset(params)['name']}.json"
        bench.main(params, out, stages=args.stages)
        print(f"wrote {out}")
        return 0
    if args.command == "make-default-data":
        make_default_data = importlib.import_module("pipeline.commands.make_default_data")

        print(f"wrote {make_default_data.main(params, large=args.large)}")
        return 0
    name = args.command.replace("-", "_")
    t0 = time.perf_counter()
    extra = {"variant": args.variant} if name == "train_gp" else {}
    if name == "mpc":
        extra = {"scenario": args.scenario, "controller": args.controller}
    if name == "bench_scale":
        extra = {"rollouts": args.rollouts}
    importlib.import_module(STAGES[name]).main(params, **extra)
    log.info("%s done in %.1f s", name, time.perf_counter() - t0)
    return 0


class Terminated(BaseException):
    """SIGTERM, raised where the main thread is, as SIGINT raises KeyboardInterrupt.

    Without it the process would end at once and leave its loky workers running their
    tasks to the end (minutes each in ``plant_models`` or the Monte Carlo); unwound, the
    worker pools are shut down (:func:`pipeline.common.pool.map_unordered`) and the
    :class:`pipeline.common.atomic.Staged` outputs removed.  A ``BaseException``, so that
    no ``except Exception`` on the way catches it.
    """


def _now(signum, frame):
    # a third kill: the unwind takes too long for the user, or Terminated was lost on the way (raised inside a
    # finaliser, which Python reports and drops): end at once, as an unhandled SIGTERM would
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


def _ignore_once(signum, frame):
    signal.signal(signal.SIGTERM, _now)


def _terminate(signum, frame):
    # a second kill while the first unwinds (pools shutting down, staged outputs removed) is ignored, so that it
    # cannot cut that clean-up short; a third ends the command at once
    signal.signal(signal.SIGTERM, _ignore_once)
    raise Terminated(signum)


@contextlib.contextmanager
def unwinding():
    """While the block runs, a SIGTERM raises :class:`Terminated` where the main thread is (as SIGINT raises
    KeyboardInterrupt), so that pools are shut down and staged outputs removed on the way out; the previous
    handler is restored after it.  Off the main thread (where Python allows no signal handler) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)


def main(argv=None):
    args = build_parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(message)s")
    progress.ENABLED = not args.quiet
    try:
        with unwinding():
            return run(args)
    except PipelineError as exc:
        if args.verbose:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
