# The pipeline/ entries of every stage's deps are written by `python -m pipeline dvc-deps` from the
# stage's import closure (a test fails when they are stale); everything else here is edited by hand.
# The benchmarks, outside the study's `dvc repro`: `dvc repro pipeline/bench/dvc.yaml` (or `make bench`)
# runs them (and whatever of the study they need) -> reports/metrics/bench_*.json and reports/benchmarks.md.
stages:
  bench_gp:
    cmd: python -m pipeline bench_gp
    wdir: ../..
    params:
      - seed
      - gp.exact
      - bench_gp
      - hv_model.arx_source
      - resources.memory_gb
    metrics:
      - reports/metrics/bench_gp.json:
          cache: false
    deps:
      - data_processed/discrepancy.parquet
      - data_processed/runs.parquet
      - models/arx.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/peak.py
      - pipeline/common/progress.py
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/evaluate.py
      - pipeline/gp/export.py
      - pipeline/gp/health.py
      - pipeline/gp/marginal.py
      - pipeline/gp/memory.py
      - pipeline/gp/models.py
      - pipeline/gp/portable.py
      - pipeline/gp/sgpr.py
      - pipeline/gp/sizing.py
      - pipeline/gp/train.py
      - pipeline/gp/variants.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_gp.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/gp_training.py

  bench_mpc:
    cmd: python -m pipeline bench-mpc
    wdir: ../..
    params:
      - sample_time
      - hv_model.arx_source
      - mpc
      - montecarlo.controllers
    metrics:
      - reports/metrics/bench_mpc.json:
          cache: false
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/bench/__init__.py
      - pipeline/bench/dompc.py
      - pipeline/bench/matlab_style.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/peak.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/plants.py
      - pipeline/montecarlo/settings.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_mpc.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  bench_montecarlo:
    cmd: python -m pipeline bench-montecarlo
    wdir: ../..
    params:
      - seed
      - sample_time
      - hv_model.arx_source
      - mpc.N
      - mpc.Q1
      - mpc.Q2
      - mpc.R
      - mpc.acc
      - mpc.v
      - mpc.p_def
      - mpc.delta
      - mpc.delta_ext
      - mpc.n_av
      - mpc.initial_spacing
      - mpc.duration
      - mpc.exclude_start
      - mpc.slack
      - mpc.variance
      - mpc.controller_gp
      - mpc.plant_gp
      - mpc.solver
      - mpc.profiles
      - mpc.profile
      - mpc.scenarios
      - montecarlo.bench
      - montecarlo.backend
      - montecarlo.chunk
      - montecarlo.plant_gp
      - montecarlo.plants
      - montecarlo.include_noise
      - montecarlo.hv_speed_limit
      - montecarlo.controllers
      - montecarlo.confidence
      - montecarlo.bootstrap_resamples
      - mpc.variants
    metrics:
      - reports/metrics/bench_montecarlo.json:
          cache: false
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/peak.py
      - pipeline/common/pool.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/backends.py
      - pipeline/montecarlo/collector.py
      - pipeline/montecarlo/memory.py
      - pipeline/montecarlo/mixed.py
      - pipeline/montecarlo/plants.py
      - pipeline/montecarlo/rollouts.py
      - pipeline/montecarlo/settings.py
      - pipeline/montecarlo/stats.py
      - pipeline/montecarlo/tasks.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_montecarlo.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  bench_scale:
    cmd: python -m pipeline bench-scale
    wdir: ../..
    params:
      - seed
      - sample_time
      - hv_model.arx_source
      - mpc.N
      - mpc.Q1
      - mpc.Q2
      - mpc.R
      - mpc.acc
      - mpc.v
      - mpc.p_def
      - mpc.delta
      - mpc.delta_ext
      - mpc.n_av
      - mpc.initial_spacing
      - mpc.duration
      - mpc.exclude_start
      - mpc.slack
      - mpc.variance
      - mpc.controller_gp
      - mpc.plant_gp
      - mpc.solver
      - mpc.profiles
      - mpc.profile
      - mpc.scenarios
      - montecarlo.bench.scale
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - montecarlo.chunk
      - montecarlo.plant_gp
      - montecarlo.plants
      - montecarlo.include_noise
      - montecarlo.hv_speed_limit
      - mpc.variants
      - montecarlo.controllers
    metrics:
      - reports/metrics/bench_scale.json:
          cache: false
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/peak.py
      - pipeline/common/pool.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/backends.py
      - pipeline/montecarlo/collector.py
      - pipeline/montecarlo/memory.py
      - pipeline/montecarlo/mixed.py
      - pipeline/montecarlo/plants.py
      - pipeline/montecarlo/rollouts.py
      - pipeline/montecarlo/settings.py
      - pipeline/montecarlo/stats.py
      - pipeline/montecarlo/tasks.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_scale.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  bench_report:
    cmd: python -m pipeline bench_report
    wdir: ../..
    params:
      - data.dataset
    outs:
      - reports/benchmarks.md:
          cache: false
    deps:
      - reports/metrics/bench_gp.json
      - reports/metrics/bench_mpc.json
      - reports/metrics/bench_montecarlo.json
      - reports/metrics/bench_scale.json
      - reports/benchmarks
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/report/__init__.py
      - pipeline/report/benchmarks.py
      - pipeline/report/format.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_report.py
