"""The report stage: built from the tracked metrics, and loud about anything missing."""

import json
import shutil

import pytest
import yaml
from helpers import REPO

from pipeline.common.errors import PipelineError
from pipeline.stages import bench_report, report


@pytest.fixture
def work(tmp_path, monkeypatch):
    for d in ("reports", "models"):
        shutil.copytree(REPO / d, tmp_path / d, ignore=shutil.ignore_patterns("gp", "report.md") if d == "models" else None)
    shutil.copy(REPO / "dvc.lock", tmp_path / "dvc.lock")
    monkeypatch.chdir(tmp_path)
    return tmp_path, yaml.safe_load((REPO / "params.yaml").read_text())


def test_report_has_every_section_and_the_paper_numbers(work):
    tmp, params = work
    text = report.main(params).read_text()
    for heading in ("## Data and data quality", "## Identified transfer function", "## ARX+GP hold-out accuracy",
                    "## Closed loop against Tables 1-3", "## Per-driver models",
                    "## Safety under uncertain and mismatched drivers",
                    "### Does the chance constraint hold for correlated and unseen drivers?", "**Calibration**",
                    "## What the controller measures: where the HV prediction starts",
                    "## The published closed loop and what the paper's tables compared", "**Tightening units**",
                    "**What the HV's speed limit changes**", "Does P(step) track p_def?",
                    "## The drivers as a population", "**Safety over drivers**"):
        assert heading in text
    gp = json.loads((tmp / "reports/metrics/gp.json").read_text())
    assert f"{gp['exact']['rmse_arx_gp_mean']:.3f}" in text
    block = text.split("## ARX+GP hold-out accuracy")[1].split("\n## ")[0]
    for v, d in gp.items():     # each variant's fit verdict and its score on other drivers, from its metrics
        row = next(x for x in block.splitlines() if x.startswith(f"| {v} |"))
        assert row.endswith(f"| {d['grouped']['rmse']:.3f} |") and ("degenerate" in row) == d["health"]["degenerate"]
    choice = json.loads((tmp / "reports/metrics/gp_choice.json").read_text())
    assert f"picks **{choice['variant']}**" in block
    assert "508.62" in text and "23.07" in text and "1.88" in text
    mc = json.loads((tmp / "reports/metrics/montecarlo.json").read_text())
    g = mc["results"]["braking"]["own"]["gp"]["p_step_gap_ok"]
    pop = json.loads((tmp / "reports/metrics/population.json").read_text())
    pblock = text.split("## The drivers as a population")[1].split("\n## ")[0]
    for k, v in pop["summary"].items():     # each parameter's mean over the drivers, from the population metrics
        assert any(x.startswith(f"| {k} |") and f"| {v['mean']:.3f} |" in x for x in pblock.splitlines()), k
    over = mc["results"]["braking"]["population"]["gp"]["over_drivers"]["p_step_gap_ok"]
    assert f"[{over['ci_low']:.3f}, {over['ci_high']:.3f}]" in pblock
    assert f"{g['value']:.3f} [{g['ci_low']:.3f}, {g['ci_high']:.3f}]" in text
    sweep = json.loads((tmp / "reports/metrics/montecarlo_sweep.json").read_text())
    for res in sweep["runs"]:     # every sweep point whose interval misses p_def is named as such
        plant = res["plant"]
        block = text.split(f"#### {res['scenario']}, plant `{plant}`")[1].split("####")[0]
        for name, pts in res["curves"].items():
            line = next(x for x in block.splitlines() if x.startswith(f"- `{name}`: P(step) at or above p_def"))
            for k, v in pts.items():
                q = v["p_step_gap_ok"]
                assert (f"{k} ({q['value']:.3f} [" in line.split("below at")[-1]) == (q["ci_high"] < float(k)), \
                    (res["scenario"], plant, name, k)
        holds = any(all(v["p_step_gap_ok"]["meets_p_def"] for v in pts.values()) for pts in res["curves"].values())
        assert ("the chance constraint holds at every p_def swept" in block) == holds
    assert "## MPC benchmark" not in text and "## Monte-Carlo throughput" not in text   # in benchmarks.md


def test_benchmark_report_tabulates_the_benchmark_metrics(work):
    tmp, params = work
    text = bench_report.main(params).read_text()
    for heading in ("## The exact GP: dense Cholesky against conjugate gradients", "## MPC benchmark",
                    "## Monte-Carlo throughput", "## Whole repro, stage by stage"):
        assert heading in text
    bench = json.loads((tmp / "reports/metrics/bench_mpc.json").read_text())
    for name, d in bench["controllers"].items():      # each controller's row carries its own median
        row = next(x for x in text.splitlines() if x.startswith(f"| {name} |"))
        assert f"| {d['median_ms']:.3f} |" in row
    scale = json.loads((tmp / "reports/metrics/bench_scale.json").read_text())
    assert f"{scale['rollouts']} rollouts of one configuration" in text
    large = json.loads((tmp / "reports/benchmarks/repro_large.json").read_text())
    for s in large["stages"]:                         # the large set's record, stage by stage
        assert f"| {s['stage']} | {s['seconds']:.1f} |" in text


@pytest.mark.parametrize("stage,path,key", [
    ("report", "reports/metrics/gp.json", ("exact", "nlpd_mean")),
    ("report", "reports/metrics/mpc.json", ("table",)),
    ("report", "reports/metrics/montecarlo.json", ("results", "braking", "own", "csm")),
    ("report", "reports/metrics/montecarlo_sweep.json", None),
    ("report", "reports/metrics/mpc_profiles.json", ("ladder",)),
    ("report", "reports/metrics/replay.json", None),
    ("report", "reports/metrics/plant_models.json", None),
    ("bench_report", "reports/metrics/bench_mpc.json", None),
    ("bench_report", "reports/metrics/bench_montecarlo.json", ("workers",)),
    ("bench_report", "reports/metrics/bench_scale.json", ("peak_rss_main_mb",))])
def test_report_fails_loudly_on_missing_metrics(work, stage, path, key):
    tmp, params = work
    target = tmp / path
    if key is None:
        target.unlink()
        match = f"{path}: missing"
    else:
        data = json.loads(target.read_text())
        node = data
        for k in key[:-1]:
            node = node[k]
        del node[key[-1]]
        target.write_text(json.dumps(data))
        match = f"{path}: missing key {'.'.join(key)}"
    module = {"report": report, "bench_report": bench_report}[stage]
    with pytest.raises(PipelineError, match=match):
        module.main(params)
    assert not (tmp / "reports/report.md").exists() or "Study report" in (tmp / "reports/report.md").read_text()


def test_collisions_above_the_own_plants_are_each_given_the_reason_the_data_shows():
    # a constructed study: a controller that predicts a gap response (`gapc`) and one that does not (`plain`);
    # in scenario A the gap-predicting one collides only under velocity-only humans (its prediction is wrong
    # there), the plain one under the persistent (correlated) velocity-only human; in scenario B the
    # gap-predicting one also collides under the human who answers the gap, so its prediction explains nothing
    from types import SimpleNamespace

    from pipeline.report.montecarlo.collisions import collisions_above_own, collisions_section
    from pipeline.study.plant_entry import PlantEntry

    def rate(v):
        return {"collision_rate": {"value": v, "ci_low": 0.0, "ci_high": v, "count": int(100 * v)}}

    plants = {name: PlantEntry.of(name, {"model": model}) for name, model in
              (("own", "own"), ("vel", "leave_one_driver_out"), ("corr", "own"), ("gap", "lodo_gap"))}
    settings = SimpleNamespace(plants=plants, scenarios=("A", "B"), controllers=("plain", "gapc"),
                               closed_loop=SimpleNamespace(variants={"gapc": {"kind": "gp", "spacing_prediction": True}}))
    a = {"own": {"plain": rate(0.0), "gapc": rate(0.0)}, "vel": {"plain": rate(0.0), "gapc": rate(0.3)},
         "corr": {"plain": rate(0.1), "gapc": rate(0.2)}, "gap": {"plain": rate(0.0), "gapc": rate(0.0)}}
    b = {"own": {"plain": rate(0.0), "gapc": rate(0.0)}, "vel": {"plain": rate(0.0), "gapc": rate(0.3)},
         "corr": {"plain": rate(0.0), "gapc": rate(0.0)}, "gap": {"plain": rate(0.0), "gapc": rate(0.1)}}
    correlation = {"own": 0.0, "vel": 0.0, "corr": 0.9, "gap": 0.9}
    found = {(sc, pl, c): why for sc, pl, c, _, _, why in
             collisions_above_own({"A": a, "B": b}, settings, correlation)}
    assert found == {("A", "vel", "gapc"): "prediction", ("A", "corr", "plain"): "persistence",
                     ("A", "corr", "gapc"): "prediction", ("B", "vel", "gapc"): "unexplained",
                     ("B", "gap", "gapc"): "persistence"}
    text = "\n".join(collisions_section({"A": a, "B": b}, settings, correlation))
    assert "5 scenario x plant x controller cases" in text and "2 by prediction" in text
    assert "2 by persistence" in text and "1 by unexplained" in text
    none = "\n".join(collisions_section({"A": {p: a["own"] for p in plants}}, SimpleNamespace(
        **{**settings.__dict__, "scenarios": ("A",)}), correlation))
    assert "**Answer:** none" in none
