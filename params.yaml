# All tunables of the study.  Each stage reads only its own section (plus
# `sample_time` and `seed`); dvc.yaml lists the keys each stage depends on.

sample_time: 0.1          # T of the paper, s: resampling grid, ARX discretisation, MPC step
seed: 0
resources:
  # Memory the GP stages may use (GiB), or auto = 80 % of what the machine has available when a
  # stage starts. A GP that would need more is refused before training, with the estimate and the
  # params to change (docs/scaling.md).
  memory_gb: auto

data:
  # Which dataset the pipeline runs on.  `default` is shipped with the repository
  # (made by the toolkit's driver simulator); `g1` is the paper's driving-simulator
  # log set, placed in data_raw/ by `python -m pipeline fetch-paper-data`.
  dataset: default
  datasets:
    default:
      sources:
        - path: data_raw/default_drivers.mat
      train: [logdata1_SA, logdata1_SB, logdata2_SB, logdata2_SC, logdata3_SB, logdata3_SC]
      test: [logdata1_SC, logdata2_SA, logdata3_SA]
    large:
      # `python -m pipeline make-default-data --large` writes it (not committed); every tenth driver is test
      sources:
        - path: data_raw/large_drivers.mat
      test: [logdata1_D009, logdata2_D009, logdata3_D009, logdata1_D019, logdata2_D019, logdata3_D019,
             logdata1_D029, logdata2_D029, logdata3_D029, logdata1_D039, logdata2_D039,
             logdata3_D039, logdata1_D049, logdata2_D049, logdata3_D049, logdata1_D059,
             logdata2_D059, logdata3_D059, logdata1_D069, logdata2_D069, logdata3_D069,
             logdata1_D079, logdata2_D079, logdata3_D079, logdata1_D089, logdata2_D089,
             logdata3_D089, logdata1_D099, logdata2_D099, logdata3_D099]
    ngsim:
      # 120 NGSIM I-80 car-following pairs (real drivers, congested traffic), placed in data_raw/ by
      # `python -m pipeline import-pairs PATH` (docs/ngsim.md); each pair is one run of its own driver, split as
      # the folder's manifest says
      sources:
        - path: data_raw/ngsim_i80
          format: pairs
    g1:
      sources:
        - path: data_raw/G1.mat
      # The paper's hold-out split (Sec. 2.4); runs not named go to train.
      train: [logdata1_YN, logdata1_ZH, logdata2_ZH, logdata2_RZ, logdata3_ZH, logdata3_RZ]
      test: [logdata1_RZ, logdata2_YN, logdata3_YN]

ingest:
  max_gap: 1.0            # s; a longer hole in the clock is an error
  quality:
    policy: keep          # keep | interpolate | mask (see pipeline/data/quality.py)
    speed_min: 0.0        # m/s
    speed_max: 70.0       # m/s
    accel_max: 15.0       # m/s^2, for logged accelerations and velocity jumps

identify:
  subset: train           # runs whose averages are fitted: train (honest hold-out) | all
  traces: scenarios       # scenarios: fit jointly to each scenario's average; pooled: the one pooled average
  n_starts: 8
  max_nfev: 400
  # One model per driver, per dataset and per leave-one-driver-out group, each fitted
  # jointly to the group's individual runs (all splits); reported, and selectable below.
  groups:
    n_starts: 4
    # Above kfold_above drivers the leave-one-driver-out fits (and the Monte-Carlo mismatch
    # plants' controllers) become k-fold by driver: `folds` fits, each leaving out a fold.
    kfold_above: 20
    folds: 10
    kfold_starts: 1       # starts of a k-fold leave-out fit (90 % of the data: the pooled fit is next to its optimum)
  workers: 2              # the per-driver, per-dataset and leave-out fits as parallel tasks (1 = in this process)
  backend: loky           # loky | dask (pipeline/common/pool.py)
  initial: paper           # the first start: paper = eq. (11) (pipeline/paper.py), or {K: .., Tz: .., gamma: .., Tw: .., Td: ..}
  bounds:
    K: [0.5, 1.5]
    Tz: [0.0, 15.0]
    gamma: [0.2, 2.0]
    Tw: [0.3, 10.0]
    Td: [0.05, 2.0]

# Does the human answer to the gap? eq. (1) plus a response to the spacing error
# gap - g0 - h v_H (pipeline/hv/spacing.py, docs/spacing.md); k_g = 0 is eq. (1).
identify_spacing:
  subset: train           # the pooled fit's runs (scored on the others): train | all
  form: lag               # lag: k_g exp(-Td s)/(eq. 1's denominator) on the error; command: through all of eq. (1)
  gap_weight: 0.05        # m/s of velocity residual per m of gap residual in the objective
  fixed: {K: 1.0}         # held, not fitted: K = 1 (a gap-keeping driver matches the speed ahead; else K and h trade)
  n_starts: 2             # starts of the pooled fit (the first at `initial`)
  group_starts: 1         # starts of the per-group fits (from the pooled fit)
  max_nfev: 200
  bootstrap:              # intervals: refits on runs drawn with replacement, each from the pooled fit
    resamples: 30
    max_nfev: 60
    tolerance: 1.0e-6     # ftol = xtol of a refit (1e-8 for the fits themselves): the same k_g to 4 digits, half the time
    level: 0.95
    drivers_up_to: 20     # per-driver bootstraps only up to this many drivers
  workers: 2
  backend: loky
  initial: {K: 1.0, Tz: 6.96, gamma: 0.65, Tw: 4.76, Td: 0.512, k_g: 0.1, g0: 10.0, h: 1.5}
  bounds:
    K: [0.5, 1.5]
    Tz: [0.0, 15.0]
    gamma: [0.2, 4.0]
    Tw: [0.3, 10.0]
    Td: [0.05, 2.0]
    k_g: [-0.5, 2.0]      # 1/s; negative (speeding up as the gap closes) is allowed, so the sign is measured
    g0: [0.0, 60.0]       # m, positions as logged (the gap includes a vehicle length)
    h: [0.0, 4.0]         # s

# The human models on car-following pairs (stage car_following, docs/ngsim.md): each calibrated pooled on the
# train runs by seeded differential evolution, then free-run on the test runs from their recorded states and
# scored by spacing (net gap) and speed RMSE; beside the published calibrations when the pair folder has them.
car_following:
  optimiser: {maxiter: 60, popsize: 15}   # scipy's differential_evolution, seeded by `seed`, L-BFGS-B polish
  comparison:                             # IDM, Gipps and OVM (pipeline/hv/carfollowing.py), one fit per objective
    models: [idm, gipps, ovm]
    objectives: [spacing, speed]          # RMSE of the gap, of the speed
    aggregate: pooled                     # pooled: RMSE over all samples | mean: mean of the pairs' RMSEs
  human:                                  # the toolkit's human: eq. (1) + the spacing response (lag form, K = 1)
    objective: spacing
    aggregate: mean
    bounds:
      K: [1.0, 1.0]
      Tz: [0.0, 15.0]
      gamma: [0.2, 4.0]
      Tw: [0.3, 10.0]
      Td: [0.05, 2.0]
      k_g: [-0.5, 2.0]
      g0: [0.0, 20.0]       # m, net gap at standstill
      h: [0.0, 4.0]
      anchor: [0.0, 1.0]    # share of g0 taken from the pair's initial gap (pipeline/hv/pairs.py anchored_g0)
  protocol_tolerance: 0.03  # the toolkit's IDM on the published IDM parameters within 3 % of the published RMSE
  # the GP on top of the spacing model (gp.sparse on the train pairs' eq. 10 rows, every gp_data.subsample-th): its
  # one-step scores, and the free-run band of the gap from `samples` seeded runs of the GP-corrected model
  band: {samples: 200, level: 0.95}
  # the train drivers as Monte-Carlo plants (models/car_following_plants/; montecarlo plants car_following and
  # car_following_idm): a driver is in the tail plant when its desired gap g0 + h v at v = tail_speed (m/s, the
  # platoon's speeds) is at or below the `tail` quantile of the population's
  plants: {tail: 0.05, tail_speed: 15.0}
  # level of the per-driver intervals of k_g, g0, h (Wald, the residuals' AR(1) counted: pipeline/hv/pairs.py)
  driver_intervals: 0.95
  workers: 2
  backend: loky

discretise:
  pade_order: 2
  # the paper's eq. (11) is discretised too (models/arx.json `paper`); its values live in pipeline/paper.py

hv_model:
  # Which ARX the GP and MPC stages use: paper (eq. 11) | fitted (pooled fit) |
  # driver:NAME (that driver's own fit, e.g. driver:SA) | dataset:FILE | without:NAME
  arx_source: paper

gp_data:
  subsample: 5            # every 5th point of each train run (the paper's 20%)
  offset: 0

gp:
  experiment: hv-discrepancy   # MLflow experiment name
  variants: [exact, sparse, svgp]
  latency_repeats: 300
  # A fitted GP is checked for a degenerate optimum (pipeline/gp/health.py, docs/gp-and-mlflow.md): an
  # outputscale beyond max_outputscale_ratio x var(target) (the ridge where it trades against the constant
  # mean), a lengthscale below min_lengthscale_ratio x the inputs' resolution (the median distance between
  # consecutive training inputs), a noise below min_noise_ratio x var(target). A flagged fit is trained again
  # with its hyperparameters held to those bounds (refit); a fit still degenerate, or one whose hold-out RMSE
  # is above the ARX's, is flagged in the metrics, its health.json and its MLflow run (tag gp_health).
  health: {max_outputscale_ratio: 10.0, min_lengthscale_ratio: 1.0, min_noise_ratio: 0.01, refit: true}
  # Each variant is also scored on drivers it was not conditioned on: folds of whole training drivers, each
  # predicted by the variant conditioned on the other folds with its fitted hyperparameters (pipeline/gp/grouped.py;
  # one fold per driver up to `folds` drivers). gp_metrics writes the best sound variant to
  # reports/metrics/gp_choice.json: what `auto` in mpc.controller_gp / mpc.plant_gp / montecarlo.mismatch_gp uses.
  selection: {folds: 10}
  exact:
    ard: false            # the paper's isotropic SE kernel; true = one lengthscale per input
    optimizer: lbfgs      # adam | lbfgs (L-BFGS, strong Wolfe line search, 20 evaluations per step)
    lr: 1.0
    iterations: 30        # optimiser steps at most
    tolerance: 1.0e-6     # stop when the loss changes less than this (relative) between steps
    init: {lengthscale: 5.0, noise_fraction: 0.1}
    # Large data: the exact GP trains on at most max_points rows (a deterministic subset, the same
    # share of every run; null = all), with dense Cholesky up to max_cholesky_size rows and
    # gpytorch's conjugate gradients + stochastic Lanczos quadrature above (cg_tolerance,
    # num_trace_samples probe vectors, fixed for the run). max_preconditioner_size stays 0: with
    # fixed probes this gpytorch's pivoted-Cholesky preconditioner biases the log determinant
    # (measured on the default data: -657 instead of -4.5 at one point; docs/scaling.md).
    max_points: 3000
    max_cholesky_size: 6000   # dense up to here, CG above (bench_gp measures both on the same rows)
    cg_tolerance: 0.001
    max_preconditioner_size: 0
    num_trace_samples: 30
    lanczos_iterations: 50   # Lanczos quadrature steps per probe (gpytorch's default 20 biased the fit)
  sparse:
    ard: false
    num_inducing: 50
    optimizer: adam
    lr: 0.1
    iterations: 200
    tolerance: 1.0e-6
    init: {lengthscale: 5.0, noise_fraction: 0.1}
  svgp:
    ard: false
    num_inducing: 100
    lr: 0.03
    epochs: 60
    batch_size: 256
    max_steps: 6000       # mini-batch steps in total at most: fewer whole epochs on large data (null = no cap)
    device: cpu           # torch device of training: cpu | cuda | cuda:N (a CUDA build of torch)
    init: {lengthscale: 5.0, noise_fraction: 0.1}

bench_gp:
  # rows of the dense-vs-CG comparison: the exact variant's training rows, thinned (stratified by run)
  # to at most this many, so that the comparison stays minutes on a large dataset (G1: all 2,155)
  max_points: 2500
  # one evaluation of the exact objective (log marginal likelihood and gradient) against one dpotrf + dpotri of
  # the same matrix, on one BLAS thread, at these numbers of rows (medians of `repeats`, alternated)
  evaluation: {sizes: [500, 1080, 2160, 3000], repeats: 7}

mpc:
  # Paper Sec. 4.1; T is sample_time.
  N: 10
  Q1: 5.0
  Q2: 5.0
  R: 10.0
  acc: [-5.0, 5.0]        # m/s^2
  v: [-35.0, 35.0]        # m/s
  p_def: 0.95
  delta: 20.0             # m
  delta_ext: 0.0          # m
  n_av: 2                 # number of AVs ahead of the HV (any N_a >= 1)
  initial_spacing: 20.0   # m: AV1 at 0, AV2 at -20, HV at -40
  duration: 30.0          # s
  exclude_start: 5.0      # s: the minimum gaps "after 5 s" skip the start, where the gap equals Delta
  slack: {l1: 10000.0, l2: 100.0}   # exact L1 penalty (plus a small quadratic term) on the soft safety constraints
  variance: plan          # plan: GP variance along the shifted previous plan | symbolic: in the decision variables
  controller_gp: sparse   # GP inside the GP-MPC (closed form, CasADi)
  plant_gp: exact         # GP of the simulated HV (eq. 13)
  solver:
    # qp: each step a condensed QP solved by DAQP (pipeline/mpc/qp.py; the GP-MPC's mean linearised
    #     and iterated, IPOPT on a step that does not converge) | sqp (CasADi sqpmethod) | ipopt:
    #     the CasADi references (pipeline/mpc/nlp.py)
    name: qp
    qp_max_iter: 20       # qp: QPs per GP-MPC step at most (1 = real-time iteration, no convergence test)
    qp_tol: 1.0e-9        # qp: KKT tolerance of the GP-MPC step (m/s^2 on the accelerations, m on the HV gap)
    qpsol: daqp           # sqp: daqp | qpoases | qrqp | osqp (CasADi conic plugins)
    sqp_max_iter: 20
    max_iter: 100         # IPOPT
    tol: 1.0e-8
  controllers: [nominal, gp, csm]
  # Which conventions the controllers and the plant follow: a named entry of `profiles`
  # (dvc exp run -S mpc.profile=published_code).  A profile sets, per controller (`all` or a kind),
  # the Settings fields vel_change / acc_change (weights of the velocity- and acceleration-change
  # terms that eq. 21a does not print), hard_gaps (hard safety constraints) and tightening
  # (variance: eq. 21f | std: the published code's standard deviation), and under `plant` the
  # plant and measurement conventions of pipeline/mpc/plant.py PlantOptions.
  profile: printed
  profiles:
    printed: {}                 # eq. (13), (21), (22) as printed
    published_code:             # what the published MATLAB scripts do (../shared/reference/README.md)
      controllers:
        all: {prediction_start: measured}
        nominal: {vel_change: 5.0, acc_change: 10.0, hard_gaps: true}   # Q and R of its cost; hard gaps
        gp: {tightening: std}
      plant: {av_delay: 1, gp_input: measured, position_update: new}
    like_for_like:              # the nominal script's change terms for every controller, else as printed
      controllers:
        all: {vel_change: 5.0, acc_change: 10.0}
    measured_start:             # (21d) from the measured HV velocities instead of the controllers' own ARX filter
      controllers:
        all: {prediction_start: measured}
  # Named controllers: a kind and Settings fields (pipeline/mpc/settings.py); list them in
  # montecarlo.controllers.  residual_rho: estimated takes the AR(1) coefficient of the controller's
  # own residual model (plant_models -> models/plants/residuals.json; per leave-one-driver-out fold
  # from the other drivers only).
  variants:
    gp_ar1:                 # GP-MPC whose chance constraint faces a correlated deviation (pipeline/mpc/chance.py)
      kind: gp
      residual_rho: estimated
      residual_measured: true   # condition on the deviation measured now; its expectation decays as rho^i
      deviation_noise: true     # the deviation's variance includes the GP's observation noise
    gp_ar1_tail:            # gp_ar1 whose last stage also holds the gap the measured deviation is expected to
      kind: gp              # close after the horizon (residual_tail; docs/chance-constraint.md): what it buys, what it costs
      residual_rho: estimated
      residual_measured: true
      deviation_noise: true
      residual_tail: true
    gp_ar1_gap:             # gp_ar1 whose prediction (21d) includes the identified spacing response: its human
      kind: gp              # answers the gap (models/plants/own_gap/controller, lodo_gap/<d>/controller; docs/spacing.md)
      residual_rho: estimated
      residual_measured: true
      deviation_noise: true
      spacing_prediction: true
  run_scenarios: [constant, braking]   # the matrix of the mpc stage: add a name here and under scenarios
  scenarios:                           # piecewise-constant lead reference: [[t_start s, speed m/s], ...]
    constant: [[0.0, 20.0]]
    braking: [[0.0, 20.0], [15.0, 10.0]]
  bench:
    scenario: braking
    repeats: 9            # replays of the recorded closed loop per controller, the controllers alternating (per-step median)
    reference_steps: 60   # steps of the (slow) reference formulation to time

mpc_profiles:
  # Tables 1-3 under these mpc.profiles side by side, and the attribution ladder of the published
  # profile (stage mpc_profiles)
  profiles: [printed, published_code, like_for_like, measured_start]
  ladder_scenarios: [constant, braking]

replay:
  # The published nominal closed loop, step by step (stage replay; `python -m pipeline fetch-reference`).
  reference: data_raw/reference/published_nominal_braking.mat
  scenario: braking
  arx:                      # eq. (11) to four decimals, as the published scripts have it
    c: [-3.0227, 3.3543, -1.6329, 0.3014]
    b: [0.0063, -0.0303, 0.0495, -0.0254]
  tolerance: 0.01           # m/s^2
  profiles: [published_code, printed]

simulator:
  # The stochastic driver model behind data_raw/default_drivers.mat
  # (`python -m pipeline make-default-data` rewrites that file).
  drivers: [SA, SB, SC]
  scenarios: [1, 2, 3]
  duration: 180.0
  seed: 2024
  tf: {K: 1.0, Tz: 4.0, gamma: 0.8, Tw: 3.0, Td: 0.7}
  param_cv: 0.08
  td_sd: 0.1
  distraction_rate: 1.0          # episodes per minute
  distraction_duration: [2.0, 5.0]
  distraction_delay: [0.3, 1.0]
  disturbance_sd: 0.4
  disturbance_tau: 3.0
  noise_sd: 0.05
  # Each driver's response to the gap (pipeline/hv/spacing.py, form lag), each gain uniform in
  # its range, anchored on G1's per-driver fits (identify_spacing on G1: k_g 0.16-0.29 1/s,
  # h 0.8-1.9 s, g0 0-24 m); K then stays at tf.K.  null: the velocity-only human of eq. (1)
  # (the shipped data before issue 22, reproduced to 1e-12 m).
  spacing: {k_g: [0.15, 0.30], g0: [5.0, 20.0], h: [0.8, 1.9]}
  # `make-default-data --large`: the same driver model, 100 drivers x 3 scenarios (data.dataset: large)
  large: {drivers: 100, seed: 2025}

montecarlo:
  # Closed loop with uncertain and mismatched human drivers (stages plant_models,
  # montecarlo, montecarlo_sweep, bench_montecarlo).  Every rollout's random draws
  # come from (seed, scenario, plant, rollout index): all controllers face the same
  # draws (common random numbers) and the numbers do not depend on `workers`.
  rollouts: 200             # S per scenario x controller x plant
  workers: 2                # worker processes; 1 runs in this process
  backend: loky             # loky (joblib process pool) | dask (dask.distributed: scheduler below, or a LocalCluster)
  scheduler: null           # dask: scheduler address (tcp://host:8786); null = $DASK_SCHEDULER_ADDRESS or a LocalCluster
  chunk: 50                 # rollouts per task, run in lockstep (the numbers do not depend on it)
  plant_gp:                 # how the plant HV's GP is evaluated at every step
    form: grid              # grid: mean and variance tabulated and interpolated (error in models/plants/summary.json) | exact
    spacing: 0.2            # m/s between grid lines, at first (measured errors: docs/montecarlo.md)
    tolerance: 0.01         # m/s: a plant whose mean interpolation error exceeds it gets half the spacing (at most `halvings` times)
    halvings: 2
    margin: 8.0             # lengthscales of grid beyond the GP's support points (the GP's prior outside; exact if < 8)
  scenarios: [constant, braking]
  controllers: [nominal, gp, gp_ar1, gp_ar1_tail, gp_ar1_gap, csm]
  calibration: true         # count how the GP-MPCs' predicted HV positions met the realised ones
  include_noise: true       # draws from the predictive of a measurement (latent + noise variance)
  hv_speed_limit: 35.0      # m/s: the road's limit the plant HV obeys (as the AVs, mpc.v); null = none (docs/montecarlo.md)
  plants:
    # model: own (the controller's ARX + the mpc.plant_gp GP) | leave_one_driver_out |
    #        fitted_tf (pooled fitted TF + its own GP, controller keeps hv_model.arx_source) |
    #        own_gap, lodo_gap (humans who answer the gap: identify_spacing's pooled / each driver's spacing
    #        model + a GP on its discrepancies; the controllers of own / leave_one_driver_out; docs/spacing.md)
    # correlation: AR(1) coefficient of the standardised draws; `estimated` = from the data
    # The velocity-only plants (own ... fitted_tf) are the stress case: their human never answers the gap.
    own: {model: own, correlation: 0.0}
    own_correlated: {model: own, correlation: estimated}
    lodo: {model: leave_one_driver_out, correlation: 0.0}
    lodo_correlated: {model: leave_one_driver_out, correlation: estimated}
    fitted_tf: {model: fitted_tf, correlation: 0.0}
    own_gap_correlated: {model: own_gap, correlation: estimated}
    lodo_gap_correlated: {model: lodo_gap, correlation: estimated}
    # population: each rollout draws a driver at random and meets that driver's own fit (drivers: lodo_gap, the
    # spacing model + GP, or lodo, velocity only) against the controller of the fold that held the driver out;
    # P(step) and the collision rate also get intervals over the drivers drawn (docs/montecarlo.md)
    population: {model: population, drivers: lodo_gap, correlation: estimated}
    # real drivers (a dataset of car-following pairs; docs/ngsim.md): the car_following stage's fits of the train
    # drivers from their recorded runs against the controllers of the same export; `datasets`: only on those datasets
    real_population: {model: car_following, drivers: population, correlation: estimated, datasets: [ngsim]}
    real_tail: {model: car_following, drivers: tail, correlation: estimated, datasets: [ngsim]}
    real_idm: {model: car_following_idm, datasets: [ngsim]}
  mismatch_gp:              # GP variants trained by plant_models
    plant: exact
    controller: sparse
    # k-fold controllers (above identify.groups.kfold_above drivers) start at models/gp/<controller>'s
    # hyperparameters and take this many optimiser steps (a fold holds 90 % of its data)
    kfold_iterations: 100
    # a driver's plant (lodo/<d>/plant, lodo_gap/<d>) starts at the hyperparameters of the pooled plant of its model
    # (fitted_tf, own_gap), trained first, and stops when the largest entry of the loss's gradient falls to
    # gradient_tolerance (or after gp.exact.iterations steps); false: from gp.exact.init, as the pooled fits
    warm_plants: true
    gradient_tolerance: 1.0e-5
  confidence: 0.95
  bootstrap_resamples: 2000
  sweep:                    # the safety-efficiency trade-off of GP-MPC over p_def
    p_def: [0.5, 0.8, 0.9, 0.95, 0.99]
    rollouts: 100
    runs:                   # where to sweep: a scenario, a plant of montecarlo.plants, the controllers swept there
      - {scenario: braking, plant: own_correlated, controllers: [gp, gp_ar1, gp_ar1_tail]}   # velocity only: the stress case
      - {scenario: braking, plant: own_gap_correlated, controllers: [gp_ar1, gp_ar1_gap]}    # humans who answer the gap
      - {scenario: braking, plant: lodo_gap_correlated, controllers: [gp_ar1, gp_ar1_gap]}
      - {scenario: constant, plant: own_gap_correlated, controllers: [gp_ar1]}
      - {scenario: constant, plant: lodo_gap_correlated, controllers: [gp_ar1]}
  compare:                  # stage montecarlo_profiles
    rollouts: 200
    like_for_like: {profile: like_for_like, scenario: braking, plant: own}   # nominal and GP-MPC sharing one cost
    tightening: {plant: own}  # GP-MPC with the published standard-deviation tightening, every scenario
    prediction_start: {plants: [own, own_correlated], controllers: [nominal, gp]}   # measured start vs own ARX filter
    speed_limit: {plants: [own_correlated, lodo_correlated], controllers: [nominal, gp, gp_ar1], limit: null}  # vs hv_speed_limit
  bench:                    # bench_montecarlo: throughput; bench_scale: one large configuration, streamed
    rollouts: 100
    repeats: 3
    workers: [1, 2]
    scenario: braking
    plant: own
    controller: gp
    scale: {rollouts: 10000, scenario: braking, plant: own, controller: gp}
