"""The benchmark report (``reports/benchmarks.md``): wall times, memory and throughput, from the benchmark metrics.

Every figure comes from a metrics file of the benchmark pipeline
(``pipeline/bench/dvc.yaml``) or from a ``bench-repro`` record in
``reports/benchmarks/``; nothing here is typed by hand, so the page is as old as
the last benchmark run and says when and where that was.
"""

import json

from pipeline.report.format import fmt, table


def section_scalable(bench):
    """The exact GP by dense Cholesky and by conjugate gradients on the same rows (``bench_gp``)."""
    head = "## The exact GP: dense Cholesky against conjugate gradients"
    paths = bench.get("paths")
    rows = [[path, fmt(v["rmse_arx_gp_mean"], 4), fmt(v["hyperparameters"]["lengthscale"][0], 3),
             fmt(v["hyperparameters"]["noise"], 3), fmt(v["hyperparameters"]["outputscale"], 3),
             fmt(v["train_seconds"], 1), fmt(v["estimate"]["seconds_typical"], 1), fmt(v["peak_rss_mb"], 0),
             fmt(v["estimate"]["peak_bytes"] / 2 ** 20, 0)] for path, v in paths.items()]
    rel = bench.get("cg_vs_cholesky")
    return "\n".join([
        head, "",
        f"The exact GP on its {bench.get('n_train'):,} training rows by dense Cholesky and by gpytorch's conjugate "
        f"gradients + Lanczos (`bench_gp`, each in a fresh process): hold-out RMSE differs by "
        f"{fmt(100 * rel['rmse_relative'], 2)} %, lengthscale by {fmt(100 * rel['hyperparameters_relative']['lengthscale'], 1)} %, "
        f"noise by {fmt(100 * rel['hyperparameters_relative']['noise'], 1)} %.", "",
        table(["path", "ARX+GP RMSE", "lengthscale", "noise", "outputscale", "train s", "estimated s", "peak MB",
               "estimated MB"], rows)] + evaluation_rows(bench.data.get("evaluation")))


def evaluation_rows(ev):
    """The exact objective's evaluation against its LAPACK floor per size (``bench_gp``'s ``evaluation``)."""
    if not ev:
        return []
    rows = [[f"{v['n']:,}", fmt(1e3 * v["evaluation_seconds"], 1), fmt(1e3 * v["floor_seconds"], 1),
             fmt(v["ratio"], 2), fmt(1e3 * v["gpytorch_autograd_seconds"], 1), fmt(v["gpytorch_ratio"], 2)]
            for v in sorted(ev.values(), key=lambda v: v["n"])]
    return ["", "One evaluation of the exact GP's log marginal likelihood and its gradient (`pipeline/gp/marginal.py`, "
            "what training calls) against one `dpotrf` plus one `dpotri` of the same kernel matrix, and the same "
            "objective through gpytorch's automatic differentiation; one BLAS thread, medians, alternated:", "",
            table(["rows", "evaluation ms", "dpotrf + dpotri ms", "x floor", "gpytorch autograd ms", "x floor"], rows)]


def section_bench(bench):
    """Wall time of one controller call per controller and solver, and the targets (``bench_mpc``)."""
    c = bench.get("controllers")
    rows = []
    for name, d in c.items():
        diff = d.get("median_abs_control_difference_to_ipopt")
        rows.append([name, d.get("solver", ""), fmt(d["median_ms"], 3), fmt(d["p95_ms"], 3), fmt(d.get("p99_ms"), 3),
                     fmt(d["max_ms"], 3), "" if diff is None else f"{diff:.1e} / {d['max_abs_control_difference_to_ipopt']:.1e}"])
    dm = bench.get("do_mpc")
    if dm.get("measured"):
        rows.append(["do-mpc (nominal)", "ipopt", fmt(dm["median_ms"], 3), fmt(dm["p95_ms"], 3), fmt(dm["p99_ms"], 3),
                     fmt(dm["max_ms"], 3), f"{dm['median_abs_control_difference_to_nominal']:.1e} (to nominal)"])
    t = bench.get("targets")
    r = bench.get("ratios")
    return "\n".join([
        "## MPC benchmark", "",
        f"Wall time of one controller call, {bench.get('scenario')} scenario, N = {bench.get('N')}. The QP engine's "
        "rows (`qp`) are the calls on the recorded closed-loop states in order, median over "
        f"{bench.get('repeats')} replays; the others are the calls inside their own closed loops. The last column is "
        "the median / largest |first control - IPOPT's| on the same states, IPOPT started from the same plan."
        + _machine_speed(bench.get("machine")), "",
        table(["controller", "solver", "median ms", "p95 ms", "p99 ms", "max ms", "vs IPOPT"], rows), "",
        f"Ratios of medians: published code's formulation / GP-MPC {fmt(r.get('reference_over_gp'), 0)}x, CasADi SQP / "
        f"QP {fmt(r.get('gp_sqp_over_gp'), 1)}x, IPOPT / QP {fmt(r.get('gp_ipopt_over_gp'), 1)}x"
        + (f", do-mpc / nominal QP {fmt(r.get('do_mpc_over_nominal'), 0)}x" if r.get("do_mpc_over_nominal") else
           f"; do-mpc: {dm.get('why', 'not measured')}") + ". "
        f"Targets: GP-MPC median <= {t.get('gp_median_ms')} ms ({'met' if t.get('gp_median_met') else 'missed'}), "
        f"p99 <= {t.get('gp_p99_ms')} ms ({'met' if t.get('gp_p99_met') else 'missed'}); nominal and CSM median <= "
        f"{t.get('nominal_median_ms')} ms ({'met' if t.get('nominal_median_met') and t.get('csm_median_met') else 'missed'}); "
        f"median control difference <= {t.get('control_difference_median')} m/s^2 "
        f"({'met' if t.get('control_difference_met') else 'missed'})"
        + (f"; every GP-MPC of the Monte Carlo ({', '.join(t.get('every_gp_controller'))}) median "
           f"{'met' if t.get('every_gp_controller_median_met') else 'missed'}, p99 "
           f"{'met' if t.get('every_gp_controller_p99_met') else 'missed'}" if "every_gp_controller" in t else "")
        + "."])


def _machine_speed(machine):
    """The machine-speed gauge ``bench_mpc`` records around its replays, as a sentence (empty when absent)."""
    op = machine.get("small_numpy_op_us")
    if not op:
        return ""
    return (f" The machine's speed around the replays: a small numpy operation (a (1, 40) minus a (40,) array) took "
            f"{fmt(op['before'], 2)} us before and {fmt(op['after'], 2)} us after them (most of a QP-engine call is such "
            "operations and small compiled calls; on a shared machine both move together).")


def section_throughput(bench, scale):
    """Monte-Carlo rollouts per second by worker count and controller (``bench_montecarlo``), one large run (``bench_scale``)."""
    ws = bench.get("workers")
    parts = [
              "## Monte-Carlo throughput", "",
              f"`bench-montecarlo`: {bench.get('rollouts')} rollouts ({bench.get('scenario')}, plant "
              f"`{bench.get('plant')}`, {bench.get('controller')}) x {bench.get('repeats')} repeats on "
              f"{bench.get('cpu_count')} CPUs: " + ", ".join(
                  f"{w} worker(s) {fmt(v['rollouts_per_second_median'], 2)} rollouts/s" for w, v in ws.items())
              + (f"; speed-up {fmt(bench.get('speedup'), 2)}x" if "speedup" in bench.data else "")
              + f"; identical results across worker counts: {bench.get('identical_results')}. One worker per "
              "controller: " + ", ".join(f"{k} {fmt(v['rollouts_per_second_median_1_worker'], 1)} rollouts/s"
                                         for k, v in bench.get("controllers").items()) + ".", "",
              f"`bench-scale`: {scale.get('rollouts')} rollouts of one configuration ({scale.get('scenario')}, plant "
              f"`{scale.get('plant')}`, {scale.get('controller')}) with {scale.get('workers')} workers in "
              f"{fmt(scale.get('wall_seconds'), 0)} s ({fmt(scale.get('rollouts_per_second'), 1)} rollouts/s), rows "
              "streamed to Parquet and the gap percentiles read from memory-mapped traces; peak resident memory "
              f"{fmt(scale.get('peak_rss_main_mb'), 0)} MB in the main process, "
              + ", ".join(f"{fmt(m, 0)}" for m in scale.get("peak_rss_workers_mb")) + " MB in the workers."
    ]
    return "\n".join(parts)


def section_repro(records):
    """Stage-by-stage wall time and peak memory of whole ``dvc repro`` runs (``python -m pipeline bench-repro``)."""
    parts = ["## Whole repro, stage by stage", ""]
    if not records:
        return "\n".join(parts + ["No `bench-repro` record in `reports/benchmarks/` yet: "
                                   "`python -m pipeline bench-repro` writes one."])
    for path, r in records:
        rows = [[s["stage"], fmt(s["seconds"], 1), fmt(s.get("peak_tree_gib"), 2), fmt(s.get("peak_process_gib"), 2)]
                for s in r["stages"]]
        parts += [f"`{path.name}`: dataset `{r.get('dataset')}`, commit `{str(r.get('commit'))[:10]}`, started "
                  f"{r.get('started')}; {fmt(r.get('total_seconds', 0) / 60, 1)} min in all, peak "
                  f"{fmt(r.get('peak_tree_gib'), 2)} GiB." + (f" {r['note']}." if r.get("note") else ""), "",
                  table(["stage", "seconds", "peak GiB (process tree)", "peak GiB (largest process)"], rows), ""]
    return "\n".join(parts)


def repro_records(folder):
    """``[(path, record)]`` of the whole-repro records in ``folder`` (``repro_<dataset>.json``), by name."""
    out = []
    for path in sorted(folder.glob("repro_*.json")):
        r = json.loads(path.read_text())
        if isinstance(r, dict) and isinstance(r.get("stages"), list) and "total_seconds" in r:
            out.append((path, r))
    return out
