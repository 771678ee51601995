# The pipeline/ entries of every stage's deps are written by `python -m pipeline dvc-deps` from the
# stage's import closure (a test fails when they are stale); everything else here is edited by hand.
stages:
  ingest:
    cmd: python -m pipeline ingest
    params:
      - sample_time
      - data
      - ingest
    outs:
      - data_processed/runs.parquet
      - reports/data_quality.json:
          cache: false
    deps:
      - data_raw
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/data/__init__.py
      - pipeline/data/pairs.py
      - pipeline/data/quality.py
      - pipeline/data/readers.py
      - pipeline/data/tidy.py
      - pipeline/stages/__init__.py
      - pipeline/stages/ingest.py

  average:
    cmd: python -m pipeline average
    outs:
      - data_processed/averages.parquet
    deps:
      - data_processed/runs.parquet
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/data/__init__.py
      - pipeline/data/average.py
      - pipeline/stages/__init__.py
      - pipeline/stages/average.py

  identify:
    cmd: python -m pipeline identify
    params:
      - sample_time
      - seed
      - identify
      - discretise.pade_order
    outs:
      - models/transfer_function.json:
          cache: false
    deps:
      - data_processed/averages.parquet
      - data_processed/runs.parquet
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/pool.py
      - pipeline/common/progress.py
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/identify.py
      - pipeline/hv/tf.py
      - pipeline/paper.py
      - pipeline/stages/__init__.py
      - pipeline/stages/identify.py
      - pipeline/study/__init__.py
      - pipeline/study/groups.py

  identify_spacing:
    cmd: python -m pipeline identify_spacing
    params:
      - sample_time
      - seed
      - identify_spacing
      - identify.groups
      - discretise.pade_order
    outs:
      - models/spacing.json:
          cache: false
    metrics:
      - reports/metrics/spacing.json:
          cache: false
    plots:
      - reports/figures/spacing:
          cache: false
    deps:
      - data_processed/runs.parquet
      - models/transfer_function.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/pool.py
      - pipeline/common/progress.py
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/identify.py
      - pipeline/hv/identify_spacing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/identify_spacing.py
      - pipeline/study/__init__.py
      - pipeline/study/groups.py
      - pipeline/study/spacing.py

  car_following:
    cmd: python -m pipeline car_following
    params:
      - sample_time
      - seed
      - data
      - car_following
      - identify.bounds
      - discretise.pade_order
      - gp.sparse
      - gp.health
      - gp_data.subsample
    outs:
      - models/car_following.json:
          cache: false
      - models/car_following_plants
    metrics:
      - reports/metrics/car_following.json:
          cache: false
    plots:
      - reports/figures/car_following:
          cache: false
    deps:
      - data_processed/runs.parquet
      - data_raw
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/pool.py
      - pipeline/common/progress.py
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/data/__init__.py
      - pipeline/data/pairs.py
      - pipeline/data/readers.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/export.py
      - pipeline/gp/health.py
      - pipeline/gp/marginal.py
      - pipeline/gp/models.py
      - pipeline/gp/optimise.py
      - pipeline/gp/portable.py
      - pipeline/gp/residuals.py
      - pipeline/gp/settings.py
      - pipeline/gp/sgpr.py
      - pipeline/gp/train.py
      - pipeline/gp/variants.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/carfollowing.py
      - pipeline/hv/identify.py
      - pipeline/hv/identify_spacing.py
      - pipeline/hv/pairs.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/car_following.py
      - pipeline/study/__init__.py
      - pipeline/study/car_following/__init__.py
      - pipeline/study/car_following/band.py
      - pipeline/study/car_following/calibration.py
      - pipeline/study/car_following/drivers.py
      - pipeline/study/car_following/plants.py
      - pipeline/study/car_following/settings.py
      - pipeline/study/groups.py
      - pipeline/study/spacing.py

  discretise:
    cmd: python -m pipeline discretise
    params:
      - sample_time
      - discretise
    outs:
      - models/arx.json:
          cache: false
    deps:
      - models/transfer_function.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/paper.py
      - pipeline/stages/__init__.py
      - pipeline/stages/discretise.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py

  evaluate_arx:
    cmd: python -m pipeline evaluate_arx
    metrics:
      - reports/metrics/identify.json:
          cache: false
    plots:
      - reports/figures/arx:
          cache: false
    deps:
      - data_processed/runs.parquet
      - reports/data_quality.json
      - models/arx.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/tf.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/evaluate_arx.py

  discrepancy:
    cmd: python -m pipeline discrepancy
    params:
      - gp_data
      - hv_model.arx_source
    outs:
      - data_processed/discrepancy.parquet
    deps:
      - data_processed/runs.parquet
      - models/arx.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/stages/__init__.py
      - pipeline/stages/discrepancy.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py

  train_gp:
    foreach: ${gp.variants}
    do:
      cmd: python -m pipeline train_gp --variant ${item}
      params:
        - seed
        - gp.experiment
        - gp.latency_repeats
        - gp.health
        - gp.selection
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
        - pipeline/gp/grid.py
        - pipeline/gp/grouped.py
        - pipeline/gp/health.py
        - pipeline/gp/marginal.py
        - pipeline/gp/memory.py
        - pipeline/gp/models.py
        - pipeline/gp/optimise.py
        - pipeline/gp/portable.py
        - pipeline/gp/residuals.py
        - pipeline/gp/settings.py
        - pipeline/gp/sgpr.py
        - pipeline/gp/sizing.py
        - pipeline/gp/train.py
        - pipeline/gp/variants.py
        - pipeline/hv/__init__.py
        - pipeline/hv/arx.py
        - pipeline/hv/spacing.py
        - pipeline/hv/tf.py
        - pipeline/report/__init__.py
        - pipeline/report/figures.py
        - pipeline/stages/__init__.py
        - pipeline/stages/train_gp.py
        - pipeline/study/__init__.py
        - pipeline/study/artifacts.py
        - pipeline/study/gp_training.py
        - pipeline/tracking/__init__.py
        - pipeline/tracking/pyfunc.py
        - pipeline/tracking/runs.py
        - pipeline/tracking/store.py
        - pipeline/tracking/views.py

  gp_metrics:
    cmd: python -m pipeline gp_metrics
    params:
      - gp.variants
    metrics:
      - reports/metrics/gp.json:
          cache: false
      - reports/metrics/gp_choice.json:
          cache: false
    deps:
      - reports/metrics/gp
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/grouped.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/stages/__init__.py
      - pipeline/stages/gp_metrics.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py

  mpc:
    matrix:
      scenario: ${mpc.run_scenarios}
      controller: ${mpc.controllers}
    cmd: python -m pipeline mpc --scenario ${item.scenario} --controller ${item.controller}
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
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  mpc_metrics:
    cmd: python -m pipeline mpc_metrics
    params:
      - mpc.run_scenarios
      - mpc.controllers
    metrics:
      - reports/metrics/mpc.json:
          cache: false
    deps:
      - reports/mpc
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/paper.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc_metrics.py

  mpc_profiles:
    cmd: python -m pipeline mpc_profiles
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
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/stages/__init__.py
      - pipeline/stages/mpc_profiles.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  replay:
    cmd: python -m pipeline replay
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
    deps:
      - data_raw/reference
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/kernels.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/chance.py
      - pipeline/mpc/condense.py
      - pipeline/mpc/daqp_c.py
      - pipeline/mpc/engine.py
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/replay.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/replay.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py

  plant_models:
    cmd: python -m pipeline plant_models
    params:
      - seed
      - resources.memory_gb
      - gp_data
      - gp.exact
      - gp.sparse
      - gp.health
      - hv_model.arx_source
      - montecarlo.mismatch_gp
      - montecarlo.plant_gp
      - montecarlo.plants
      - montecarlo.workers
      - montecarlo.backend
      - montecarlo.scheduler
      - mpc.plant_gp
      - mpc.controller_gp
      - sample_time
      - discretise.pade_order
    outs:
      - models/plants
    metrics:
      - reports/metrics/plant_models.json:
          cache: false
    deps:
      - data_processed/runs.parquet
      - data_processed/discrepancy.parquet
      - models/arx.json
      - models/spacing.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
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
      - pipeline/common/scoring.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/discrepancy.py
      - pipeline/gp/evaluate.py
      - pipeline/gp/export.py
      - pipeline/gp/grid.py
      - pipeline/gp/health.py
      - pipeline/gp/marginal.py
      - pipeline/gp/memory.py
      - pipeline/gp/models.py
      - pipeline/gp/optimise.py
      - pipeline/gp/portable.py
      - pipeline/gp/residuals.py
      - pipeline/gp/settings.py
      - pipeline/gp/sgpr.py
      - pipeline/gp/sizing.py
      - pipeline/gp/train.py
      - pipeline/gp/variants.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/identify.py
      - pipeline/hv/identify_spacing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/stages/__init__.py
      - pipeline/stages/plant_models.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/gp_training.py
      - pipeline/study/groups.py
      - pipeline/study/plant_entry.py
      - pipeline/study/plant_files.py
      - pipeline/study/plant_jobs.py
      - pipeline/study/spacing.py

  population:
    cmd: python -m pipeline population
    metrics:
      - reports/metrics/population.json:
          cache: false
    plots:
      - reports/figures/population:
          cache: false
    deps:
      - models/transfer_function.json
      - models/spacing.json
      - models/plants/residuals.json
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/gp/__init__.py
      - pipeline/gp/portable.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/population.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/population.py

  montecarlo:
    cmd: python -m pipeline montecarlo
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
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - models/car_following_plants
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
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/backends.py
      - pipeline/montecarlo/collector.py
      - pipeline/montecarlo/memory.py
      - pipeline/montecarlo/mixed.py
      - pipeline/montecarlo/outputs.py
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
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py
      - pipeline/study/plant_entry.py
      - pipeline/tracking/__init__.py
      - pipeline/tracking/runs.py
      - pipeline/tracking/store.py
      - pipeline/tracking/views.py

  montecarlo_sweep:
    cmd: python -m pipeline montecarlo_sweep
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
    outs:
      - reports/montecarlo_sweep
    metrics:
      - reports/metrics/montecarlo_sweep.json:
          cache: false
    plots:
      - reports/figures/montecarlo_sweep:
          cache: false
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - reports/metrics/montecarlo.json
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
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/backends.py
      - pipeline/montecarlo/collector.py
      - pipeline/montecarlo/memory.py
      - pipeline/montecarlo/mixed.py
      - pipeline/montecarlo/outputs.py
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
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/figures.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo_sweep.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py
      - pipeline/study/plant_entry.py
      - pipeline/tracking/__init__.py
      - pipeline/tracking/runs.py
      - pipeline/tracking/store.py
      - pipeline/tracking/views.py

  montecarlo_profiles:
    cmd: python -m pipeline montecarlo_profiles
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
    deps:
      - models/arx.json
      - models/gp/sparse
      - models/gp/exact
      - models/gp/svgp
      - reports/metrics/gp_choice.json
      - models/plants
      - reports/metrics/montecarlo.json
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
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/backends.py
      - pipeline/montecarlo/collector.py
      - pipeline/montecarlo/memory.py
      - pipeline/montecarlo/mixed.py
      - pipeline/montecarlo/outputs.py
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
      - pipeline/mpc/formulation.py
      - pipeline/mpc/gp_casadi.py
      - pipeline/mpc/loop_metrics.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/nlp.py
      - pipeline/mpc/observer.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/qp.py
      - pipeline/mpc/qp_compiled.py
      - pipeline/mpc/qp_reference.py
      - pipeline/mpc/scenario.py
      - pipeline/mpc/settings.py
      - pipeline/mpc/sqp/__init__.py
      - pipeline/mpc/sqp/convexify.py
      - pipeline/mpc/sqp/fused.py
      - pipeline/mpc/sqp/iteration.py
      - pipeline/mpc/sqp/kkt.py
      - pipeline/mpc/sqp/linearise.py
      - pipeline/mpc/sqp/merit.py
      - pipeline/mpc/sqp/records.py
      - pipeline/paper.py
      - pipeline/stages/__init__.py
      - pipeline/stages/montecarlo_profiles.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py
      - pipeline/study/plant_entry.py
      - pipeline/tracking/__init__.py
      - pipeline/tracking/runs.py
      - pipeline/tracking/store.py
      - pipeline/tracking/views.py

  report:
    cmd: python -m pipeline report
    params:
      - data.dataset
      - sample_time
      - discretise.pade_order
      - mpc.N
      - gp.variants
      - montecarlo.plants
      - montecarlo.scenarios
      - montecarlo.controllers
    outs:
      - reports/report.md:
          cache: false
    deps:
      - models/spacing.json
      - reports/metrics/spacing.json
      - reports/metrics/car_following.json
      - reports/figures/car_following
      - reports/metrics/plant_models.json
      - reports/data_quality.json
      - models/transfer_function.json
      - models/arx.json
      - reports/metrics/identify.json
      - reports/metrics/gp.json
      - reports/metrics/gp_choice.json
      - reports/metrics/population.json
      - reports/figures/population
      - reports/metrics/mpc.json
      - reports/metrics/montecarlo.json
      - reports/metrics/montecarlo_sweep.json
      - reports/metrics/montecarlo_profiles.json
      - reports/metrics/mpc_profiles.json
      - reports/metrics/replay.json
      - reports/figures/arx
      - reports/figures/gp
      - reports/figures/mpc
      - reports/figures/montecarlo
      - reports/figures/montecarlo_sweep
      - reports/figures/replay
      - reports/figures/spacing
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/cli.py
      - pipeline/common/__init__.py
      - pipeline/common/atomic.py
      - pipeline/common/config.py
      - pipeline/common/errors.py
      - pipeline/common/peak.py
      - pipeline/common/progress.py
      - pipeline/common/signals.py
      - pipeline/data/__init__.py
      - pipeline/data/quality.py
      - pipeline/gp/__init__.py
      - pipeline/gp/health.py
      - pipeline/gp/memory.py
      - pipeline/gp/portable.py
      - pipeline/gp/settings.py
      - pipeline/gp/variants.py
      - pipeline/hv/__init__.py
      - pipeline/hv/arx.py
      - pipeline/hv/carfollowing.py
      - pipeline/hv/spacing.py
      - pipeline/hv/tf.py
      - pipeline/montecarlo/__init__.py
      - pipeline/montecarlo/plants.py
      - pipeline/montecarlo/settings.py
      - pipeline/mpc/__init__.py
      - pipeline/mpc/measurement.py
      - pipeline/mpc/plant.py
      - pipeline/mpc/settings.py
      - pipeline/paper.py
      - pipeline/report/__init__.py
      - pipeline/report/car_following.py
      - pipeline/report/control.py
      - pipeline/report/format.py
      - pipeline/report/gp.py
      - pipeline/report/identification.py
      - pipeline/report/montecarlo/__init__.py
      - pipeline/report/montecarlo/calibration.py
      - pipeline/report/montecarlo/collisions.py
      - pipeline/report/montecarlo/knowing_gap.py
      - pipeline/report/montecarlo/plants.py
      - pipeline/report/montecarlo/scenarios.py
      - pipeline/report/montecarlo/speed_limit.py
      - pipeline/report/montecarlo/tradeoff.py
      - pipeline/report/population.py
      - pipeline/report/spacing.py
      - pipeline/stages/__init__.py
      - pipeline/stages/report.py
      - pipeline/study/__init__.py
      - pipeline/study/artifacts.py
      - pipeline/study/control.py
      - pipeline/study/plant_entry.py
      - pipeline/study/population.py
