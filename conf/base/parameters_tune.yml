# Hyperparameter search with Ray Tune: kedro run --pipelines=tune (docs/scale.md; extra `ray`).
# The objective follows the space: train.* keys only -> the encoder's validation masked MSE (ASHA
# stops poor trials by epoch); any cluster.*, reachability.* or evaluation.* key -> the mean
# calibrated area of objective.method at objective.coverage from an inner CV by track over the
# train + validation tracks. Test tracks never reach a trial. Every trial is an MLflow run nested
# under the Kedro run's; the best values go to data/08_reporting/tune_best_params.yml.
tune:
  space:                    # dotted parameter key: {uniform | loguniform | randint: [low, high]} or {choice: [...]}
    train.learning_rate: {loguniform: [3.0e-4, 3.0e-3]}
    train.model.dropout: {uniform: [0.0, 0.2]}
    train.masking.ratio: {choice: [0.1, 0.15, 0.2]}
  num_samples: 8            # trials
  max_concurrent_trials: 2
  resources_per_trial:
    cpu: 1                  # Ray CPUs per trial (also the trial's torch threads when train.num_threads is null)
    gpu: 0                  # Ray GPUs per trial (train.device: auto then trains on the trial's GPU)
  search:
    algorithm: optuna       # optuna (TPE) | hyperopt (the paper's) | random
    seed: 42
  scheduler:
    name: asha              # asha: stop poor encoder trials early (per-epoch reports) | fifo: run every trial out
    grace_period: 1         # epochs before ASHA may stop a trial
    reduction_factor: 2
  objective:                # calibrated-area objective (spaces beyond train.*)
    method: raw_clusters    # baseline | all_history | raw_clusters | transformer_clusters (one encoder per trial) | physics
    coverage: 0.95          # calibrated to this coverage (cross-conformal over the inner folds), final step
    inner_folds: 3          # CV folds by track over the train + validation tracks
  ray:
    address: null           # null: start a local Ray (or join RAY_ADDRESS); "host:6379" / "auto": join that cluster
    num_cpus: null          # local Ray's cores (null: the machine's)
    storage_path: null      # Ray Tune's trial folder (null: a temp folder, removed); a shared path on a cluster
