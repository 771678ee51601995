stages:
  ingest:
    cmd: python -m pipeline ingest
    deps:
      - pipeline/stages/ingest.py
      - pipeline/data
      - pipeline/atomic.py
      - pipeline/config.py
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
      - pipeline/stages/average.py
      - pipeline/data/average.py
      - data_processed/runs.parquet
    outs:
      - data_processed/averages.parquet

  identify:
    cmd: python -m pipeline identify
    deps:
      - pipeline/stages/identify.py
      - pipeline/hv/identify.py
      - pipeline/hv/tf.py
      - pipeline/hv/arx.py
      - data_processed/averages.parquet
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
      - pipeline/stages/discretise.py
      - pipeline/hv/tf.py
      - pipeline/hv/arx.py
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
      - pipeline/stages/evaluate_arx.py
      - pipeline/hv/arx.py
      - pipeline/metrics.py
      - pipeline/plots.py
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
      - pipeline/stages/discrepancy.py
      - pipeline/gp/discrepancy.py
      - pipeline/hv/arx.py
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
        - pipeline/stages/train_gp.py
        - pipeline/gp/models.py
        - pipeline/gp/train.py
        - pipeline/gp/export.py
        - pipeline/gp/portable.py
        - pipeline/gp/evaluate.py
        - pipeline/tracking.py
        - pipeline/hv/arx.py
        - pipeline/plots.py
        - data_processed/discrepancy.parquet
        - data_processed/runs.parquet
        - models/arx.json
      params:
        - seed
        - gp.experiment
        - gp.latency_repeats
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

  gp_metrics:
    cmd: python -m pipeline gp_metrics
    deps:
      - pipeline/stages/gp_metrics.py
      - reports/metrics/gp
    params:
      - gp.variants
    metrics:
      - reports/metrics/gp.json:
          cache: false
