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
