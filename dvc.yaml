stages:
  ingest:
    cmd: python -m pipeline ingest
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/__init__.py
      - pipeline/data/quality.py
      - pipeline/data/readers.py
      - pipeline/data/tidy.py
      - pipeline/errors.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/ingest.py
      - data_raw
    params:
      - sample_time
      - data
      - ingest
    outs:
      - data_processed/runs.parquet
      - reports/data_quality.json:
          cache: false

  average:
    cmd: python -m pipeline average
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/__init__.py
      - pipeline/data/average.py
      - pipeline/errors.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/average.py
      - data_processed/runs.parquet
    outs:
      - data_processed/averages.parquet

  identify:
    cmd: python -m pipeline identify
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/identify.py
      - pipeline/hv/tf.py
      - pipeline/metrics.py
      - pipeline/parallel.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/identify.py
      - data_processed/averages.parquet
      - data_processed/runs.parquet
    params:
      - sample_time
      - seed
      - identify
      - discretise.pade_order
      - discretise.paper_tf
    outs:
      - models/transfer_function.json:
          cache: false

  discretise:
    cmd: python -m pipeline discretise
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/discretise.py
      - models/transfer_function.json
    params:
      - sample_time
      - discretise
    outs:
      - models/arx.json:
          cache: false

  evaluate_arx:
    cmd: python -m pipeline evaluate_arx
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/metrics.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/evaluate_arx.py
      - data_processed/runs.parquet
      - reports/data_quality.json
      - models/arx.json
    metrics:
      - reports/metrics/identify.json:
          cache: false
    plots:
      - reports/figures/arx:
          cache: false

  discrepancy:
    cmd: python -m pipeline discrepancy
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/discrepancy.py
      - data_processed/runs.parquet
      - models/arx.json
    params:
      - gp_data
      - hv_model.arx_source
    outs:
      - data_processed/discrepancy.parquet

  train_gp:
    foreach: ${gp.variants}
    do:
      cmd: python -m pipeline train_gp --variant ${item}
      deps:
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/artifacts.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/config.py
        - pipeline/errors.py
        - pipeline/gp/__init__.py
        - pipeline/gp/discrepancy.py
        - pipeline/gp/evaluate.py
        - pipeline/gp/export.py
        - pipeline/gp/memory.py
        - pipeline/gp/models.py
        - pipeline/gp/portable.py
        - pipeline/gp/size.py
        - pipeline/gp/train.py
        - pipeline/hv/__init__.py
        - pipeline/hv/arx.py
        - pipeline/hv/tf.py
        - pipeline/metrics.py
        - pipeline/mlflow_gp.py
        - pipeline/peak.py
        - pipeline/plots.py
        - pipeline/progress.py
        - pipeline/stages/__init__.py
        - pipeline/stages/train_gp.py
        - pipeline/tracking.py
        - pipeline/training.py
        - data_processed/discrepancy.parquet
        - data_processed/runs.parquet
        - models/arx.json
      params:
        - seed
        - gp.experiment
        - gp.latency_repeats
        - resources.memory_gb
        - gp.${item}
        - gp_data.subsample
        - hv_model.arx_source
        - data.dataset
      outs:
        - models/gp/${item}
      metrics:
        - reports/metrics/gp/${item}.json:
            cache: false
      plots:
        - reports/figures/gp/${item}:
            cache: false

  bench_gp:
    cmd: python -m pipeline bench_gp
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/evaluate.py
      - pipeline/gp/export.py
      - pipeline/gp/memory.py
      - pipeline/gp/models.py
      - pipeline/gp/portable.py
      - pipeline/gp/size.py
      - pipeline/gp/train.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/metrics.py
      - pipeline/peak.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_gp.py
      - pipeline/training.py
      - data_processed/discrepancy.parquet
      - data_processed/runs.parquet
      - models/arx.json
    params:
      - seed
      - gp.exact
      - bench_gp
      - hv_model.arx_source
      - resources.memory_gb
    metrics:
      - reports/metrics/bench_gp.json:
          cache: false

  gp_metrics:
    cmd: python -m pipeline gp_metrics
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/gp_metrics.py
      - reports/metrics/gp
    params:
      - gp.variants
    metrics:
      - reports/metrics/gp.json:
          cache: false

  mpc:
    matrix:
      scenario: ${mpc.run_scenarios}
      controller: ${mpc.controllers}
    cmd: python -m pipeline mpc --scenario ${item.scenario} --controller ${item.controller}
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc.py
      - pipeline/study.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
    params:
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
      - mpc.scenarios.${item.scenario}
      - mpc.variants
    outs:
      - reports/mpc/${item.scenario}_${item.controller}.json:
          cache: false
    plots:
      - reports/mpc/${item.scenario}_${item.controller}.csv:
          cache: false
          x: time
          y: gap_hv_av
      - reports/figures/mpc/${item.scenario}_${item.controller}.png:
          cache: false

  mpc_metrics:
    cmd: python -m pipeline mpc_metrics
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/progress.py
      - pipeline/published.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc_metrics.py
      - reports/mpc
    params:
      - mpc.run_scenarios
      - mpc.controllers
    metrics:
      - reports/metrics/mpc.json:
          cache: false

  mpc_profiles:
    cmd: python -m pipeline mpc_profiles
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/progress.py
      - pipeline/published.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc_profiles.py
      - pipeline/study.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
    params:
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
      - mpc.profile
      - mpc.profiles
      - mpc.controllers
      - mpc.run_scenarios
      - mpc.scenarios
      - mpc_profiles
      - mpc.variants
    metrics:
      - reports/metrics/mpc_profiles.json:
          cache: false

  replay:
    cmd: python -m pipeline replay
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/replay.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/published.py
      - pipeline/stages/__init__.py
      - pipeline/stages/replay.py
      - pipeline/study.py
      - data_raw/reference
    params:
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
      - mpc.profile
      - mpc.profiles
      - mpc.scenarios
      - replay
    metrics:
      - reports/metrics/replay.json:
          cache: false
    plots:
      - reports/figures/replay:
          cache: false

  bench_mpc:
    cmd: python -m pipeline bench-mpc
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/dompc.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_mpc.py
      - pipeline/study.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
    params:
      - sample_time
      - hv_model.arx_source
      - mpc
    metrics:
      - reports/metrics/bench_mpc.json:
          cache: false

  plant_models:
    cmd: python -m pipeline plant_models
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/export.py
      - pipeline/gp/grid.py
      - pipeline/gp/memory.py
      - pipeline/gp/models.py
      - pipeline/gp/portable.py
      - pipeline/gp/residuals.py
      - pipeline/gp/size.py
      - pipeline/gp/train.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/plant_models.py
      - pipeline/training.py
      - data_processed/runs.parquet
      - data_processed/discrepancy.parquet
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
    params:
      - seed
      - resources.memory_gb
      - gp_data
      - gp.exact
      - gp.sparse
      - hv_model.arx_source
      - montecarlo.mismatch_gp
      - montecarlo.plant_gp
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - mpc.plant_gp
      - mpc.controller_gp
    outs:
      - models/plants

  montecarlo:
    cmd: python -m pipeline montecarlo
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/distribute.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/montecarlo.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo.py
      - pipeline/stats.py
      - pipeline/study.py
      - pipeline/tracking.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/plants
    params:
      - resources.memory_gb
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
      - montecarlo.rollouts
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - montecarlo.chunk
      - montecarlo.plant_gp
      - montecarlo.scenarios
      - montecarlo.controllers
      - montecarlo.include_noise
      - montecarlo.hv_speed_limit
      - montecarlo.plants
      - montecarlo.confidence
      - montecarlo.bootstrap_resamples
      - data.dataset
      - mpc.variants
      - montecarlo.calibration
    outs:
      - reports/montecarlo
    metrics:
      - reports/metrics/montecarlo.json:
          cache: false
    plots:
      - reports/figures/montecarlo:
          cache: false

  montecarlo_sweep:
    cmd: python -m pipeline montecarlo_sweep
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/distribute.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/montecarlo.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo.py
      - pipeline/stats.py
      - pipeline/study.py
      - pipeline/tracking.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/plants
      - reports/metrics/montecarlo.json
    params:
      - resources.memory_gb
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
      - montecarlo.sweep
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - montecarlo.chunk
      - montecarlo.plant_gp
      - montecarlo.include_noise
      - montecarlo.hv_speed_limit
      - montecarlo.plants
      - montecarlo.confidence
      - montecarlo.bootstrap_resamples
      - mpc.variants
      - montecarlo.controllers
    metrics:
      - reports/metrics/montecarlo_sweep.json:
          cache: false
    plots:
      - reports/figures/montecarlo_sweep:
          cache: false
    outs:
      - reports/montecarlo_sweep

  montecarlo_profiles:
    cmd: python -m pipeline montecarlo_profiles
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/distribute.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/montecarlo.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/plots.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo.py
      - pipeline/stats.py
      - pipeline/study.py
      - pipeline/tracking.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/plants
      - reports/metrics/montecarlo.json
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
      - mpc.profile
      - mpc.profiles
      - mpc.scenarios
      - montecarlo.compare
      - montecarlo.scenarios
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - montecarlo.chunk
      - montecarlo.plant_gp
      - montecarlo.plants
      - montecarlo.include_noise
      - montecarlo.hv_speed_limit
      - montecarlo.confidence
      - montecarlo.bootstrap_resamples
      - mpc.variants
    outs:
      - reports/montecarlo_profiles
    metrics:
      - reports/metrics/montecarlo_profiles.json:
          cache: false

  bench_montecarlo:
    cmd: python -m pipeline bench-montecarlo
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/distribute.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/montecarlo.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_montecarlo.py
      - pipeline/stats.py
      - pipeline/study.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/plants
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

  bench_scale:
    cmd: python -m pipeline bench-scale
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/artifacts.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/distribute.py
      - pipeline/errors.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grid.py
      - pipeline/gp/kernels.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/closed_loop.py
      - pipeline/mpc/controller.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/linearise.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/montecarlo.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/parallel.py
      - pipeline/peak.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/bench_montecarlo.py
      - pipeline/stats.py
      - pipeline/study.py
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/plants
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

  report:
    cmd: python -m pipeline report
    deps:
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/errors.py
      - pipeline/progress.py
      - pipeline/stages/__init__.py
      - pipeline/stages/report.py
      - reports/data_quality.json
      - models/transfer_function.json
      - models/arx.json
      - reports/metrics/identify.json
      - reports/metrics/gp.json
      - reports/metrics/bench_gp.json
      - reports/metrics/mpc.json
      - reports/metrics/bench_mpc.json
      - reports/metrics/montecarlo.json
      - reports/metrics/montecarlo_sweep.json
      - reports/metrics/bench_montecarlo.json
      - reports/metrics/bench_scale.json
      - reports/metrics/montecarlo_profiles.json
      - reports/metrics/mpc_profiles.json
      - reports/metrics/replay.json
      - reports/figures/arx
      - reports/figures/gp
      - reports/figures/mpc
      - reports/figures/montecarlo
      - reports/figures/montecarlo_sweep
      - reports/figures/replay
    params:
      - data.dataset
      - gp.variants
      - montecarlo.plants
      - montecarlo.scenarios
      - montecarlo.controllers
    outs:
      - reports/report.md:
          cache: false
