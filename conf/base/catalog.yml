# Datasets, grouped by pipeline, placed in Kedro's layer folders (01_raw ... 08_reporting).
# Every file is written atomically (ped_pipeline.datasets.atomic: the kedro-datasets types, a temporary
# file then os.replace); fitted artifacts carry fit stamps (ped_pipeline.datasets.stamps; docs/runs.md).
# Paths sit below ${globals:data_root}, so each environment keeps its own data.
# kedro-viz layers follow the layer order rule of docs/architecture.md (never earlier than any
# input, of the node and of the stage); a few differ from their folder, whose path stays.

# ---------------------------------------------------------------- data_processing
raw_recordings:
  type: ped_pipeline.datasets.recordings.RecordingsDataset
  path: ${runtime_params:raw_dir,${globals:raw_dir,${globals:data_root}/01_raw/demo}}
  filename_suffix: ${raw_track_suffix:${runtime_params:raw_format,sind}}
  metadata:
    kedro-viz:
      layer: raw

ingested_tracks:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/02_intermediate/ingested_tracks.parquet
  metadata:
    kedro-viz:
      layer: intermediate

tracks:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/03_primary/tracks.parquet
  metadata:
    kedro-viz:
      layer: primary

chunks:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/chunks.parquet
  metadata:
    kedro-viz:
      layer: model_input

track_split:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/track_split.parquet
  metadata:
    kedro-viz:
      layer: model_input

quarantine:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/08_reporting/quarantine.parquet
  metadata:
    kedro-viz:
      layer: reporting

data_processing_report:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/data_processing_report.json
  metadata:
    kedro-viz:
      layer: reporting

data_processing_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: data_processing_metrics  # without a prefix kedro-mlflow replaces the dataset, with a warning

chunk_context:   # one row per chunk: signal, region, crosswalk and motion at its t₀ (docs/data.md, "Context")
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/chunk_context.parquet  # beside the chunks it is joined to
  metadata:
    kedro-viz:
      layer: model_input

context_report:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/context_report.json
  metadata:
    kedro-viz:
      layer: reporting

context_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: context_metrics

# ---------------------------------------------------------------- cluster
raw_features:
  type: ped_pipeline.datasets.stamps.StampedParquetDataset
  filepath: ${globals:data_root}/07_model_output/raw_features.parquet
  fitted_with:
    - ${globals:data_root}/06_models/raw_feature_standardiser.json
  metadata:
    kedro-viz:
      layer: models

raw_feature_standardiser:
  type: ped_pipeline.datasets.stamps.StampedJSONDataset
  filepath: ${globals:data_root}/06_models/raw_feature_standardiser.json
  fitted_with:
    - ${globals:data_root}/07_model_output/raw_features.parquet
  metadata:
    kedro-viz:
      layer: models

cluster_labels:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/cluster_labels.parquet
  metadata:
    kedro-viz:
      layer: model_output

raw_cluster_index:
  type: ped_pipeline.datasets.annoy_index.AnnoyIndexDataset
  filepath: ${globals:data_root}/06_models/raw_cluster_index.ann
  fitted_with:  # one fit (fit_raw_space_node) writes the vectors, their standardiser and the index
    - ${globals:data_root}/07_model_output/raw_features.parquet
    - ${globals:data_root}/06_models/raw_feature_standardiser.json
  metadata:
    kedro-viz:
      layer: models

transformer_cluster_index:
  type: ped_pipeline.datasets.annoy_index.AnnoyIndexDataset
  filepath: ${globals:data_root}/06_models/transformer_cluster_index.ann
  derived_from:  # the vectors it indexes
    - ${globals:data_root}/07_model_output/embeddings.parquet
  metadata:
    kedro-viz:
      layer: models

cluster_report:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/cluster_report.json
  metadata:
    kedro-viz:
      layer: reporting

cluster_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: cluster_metrics  # without a prefix kedro-mlflow replaces the dataset, with a warning
  metadata:
    kedro-viz:
      layer: reporting

raw_pca_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/raw_pca.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

transformer_pca_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/transformer_pca.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- reachability
intersection_regions:
  type: ped_pipeline.datasets.atomic.JSONDataset
  filepath: ${globals:data_root}/03_primary/intersection_regions.json
  metadata:
    kedro-viz:
      layer: model_output

chunk_labels:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/04_feature/chunk_labels.parquet
  metadata:
    kedro-viz:
      layer: model_output

reachability_instances:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/reachability_instances.parquet
  metadata:
    kedro-viz:
      layer: model_output
      preview: false  # array columns (per-step lists): kedro-viz cannot serialise them

# What the methods need, assembled once per run (the method_resources node): the settings, the
# history bank and the cluster products. Memory only, passed as it is: Annoy indexes cannot be copied.
method_resources:
  type: kedro.io.MemoryDataset
  copy_mode: assign
  metadata:
    kedro-viz:
      layer: model_output

method_resources_without_context:   # the same before the chunks' context is added (its own node)
  type: kedro.io.MemoryDataset
  copy_mode: assign
  metadata:
    kedro-viz:
      layer: model_output

reachable_sets:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/reachable_sets.parquet
  metadata:
    kedro-viz:
      layer: model_output
      preview: false  # array columns (per-step lists): kedro-viz cannot serialise them

reachability_summary:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/reachability_summary.json
  metadata:
    kedro-viz:
      layer: reporting

reachability_summary_table:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/reachability_summary.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

reachability_summary_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/reachability_summary.md
  metadata:
    kedro-viz:
      layer: reporting

reachability_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: reachability_metrics  # without a prefix kedro-mlflow replaces the dataset, with a warning

# Without cv_folds: the validation (calibration) and test (calibrated) instances × method,
# predicted with train-only history and cluster spaces refitted on train (reachable_sets columns +
# split); empty with cv_folds (then the out-of-fold reachable_sets are calibrated).
calibration_sets:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/calibration_sets.parquet
  metadata:
    kedro-viz:
      layer: model_output
      preview: false  # array columns (per-step lists): kedro-viz cannot serialise them

# Locally adaptive calibration (calibration.adaptive, docs/calibration.md): the difficulty models
# d_k(x) by fold label (fitted on train tracks only; {} when disabled) and every calibrated
# instance's d_k(x) under its fold's model (instance_id, fold, difficulty_per_step).
difficulty_models:
  type: ped_pipeline.datasets.atomic.PickleDataset
  filepath: ${globals:data_root}/07_model_output/difficulty_models.pkl
  metadata:
    kedro-viz:
      layer: model_output  # fitted after reachable_sets (model_output): layers never go back

calibration_difficulty:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/calibration_difficulty.parquet
  metadata:
    kedro-viz:
      layer: model_output
      preview: false  # array column (per-step list)

# Calibration (docs/calibration.md): λ per method, level, step and fold (fold "all" for new
# pedestrians with CV, "validation" without), its summary pooled over folds, metrics, the
# coverage-area figure, Table I at equal coverage.
calibration:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/calibration.parquet
  metadata:
    kedro-viz:
      layer: model_output

calibration_summary:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/calibration_summary.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

calibration_summary_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/calibration_summary.md
  metadata:
    kedro-viz:
      layer: reporting

calibration_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: calibration

calibration_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/calibration_coverage_area.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

table_i_calibrated:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/table_i_calibrated.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

table_i_calibrated_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/table_i_calibrated.md
  metadata:
    kedro-viz:
      layer: reporting

# Per place (intersection or scene; docs/ethucy.md): every method's calibrated coverage and mean
# area at each calibration level, final step; the constant-velocity forecast's ADE / FDE.
calibration_by_place:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/calibration_by_place.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

calibration_by_place_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/calibration_by_place.md
  metadata:
    kedro-viz:
      layer: reporting

# Per context group (docs/calibration.md, "Coverage per context group"): every method's calibrated
# coverage per signal_state × motion (calibration.groups) at each level, final step, pooled and
# (calibration.mondrian) with λ per group; the Mondrian λ (empty without it).
calibration_by_context:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/calibration_by_context.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

calibration_by_context_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/calibration_by_context.md
  metadata:
    kedro-viz:
      layer: reporting

calibration_by_context_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: calibration_by_context

mondrian_calibration:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/mondrian_calibration.parquet
  metadata:
    kedro-viz:
      layer: model_output

displacement_errors:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/displacement_errors.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

displacement_errors_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/displacement_errors.md
  metadata:
    kedro-viz:
      layer: reporting

# ADE / FDE of every method's set centres beside constant velocity (docs/calibration.md, "Learned centre").
centre_errors:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/centre_errors.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

centre_errors_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/centre_errors.md
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- demo_data
# The embedded demo (docs/demo_data.md), written to the demo folder by the demo pipelines only
# (`kedro run --pipelines=demo`); its recordings are raw_recordings, so raw_dir must be that folder.
demo_traffic_lights:
  type: partitions.PartitionedDataset
  path: ${globals:data_root}/01_raw/demo
  filename_suffix: /Traffic_Lights.csv    # key Demo/demo_001 → Demo/demo_001/Traffic_Lights.csv
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: raw

demo_regions:
  type: ped_pipeline.datasets.atomic.JSONDataset
  filepath: ${globals:data_root}/01_raw/demo/Demo/regions.geojson
  metadata:
    kedro-viz:
      layer: raw

demo_ground_truth_frames:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/01_raw/demo/ground_truth_frames.parquet
  metadata:
    kedro-viz:
      layer: raw

demo_ground_truth_chunks:
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/01_raw/demo/ground_truth_chunks.parquet
  metadata:
    kedro-viz:
      layer: raw

# ---------------------------------------------------------------- demo_scoring
demo_cluster_scores:  # {raw, transformer}: ARI and purity against each ground-truth column
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/demo_cluster_scores.json
  metadata:
    kedro-viz:
      layer: reporting

demo_cluster_metrics:  # cluster_metrics.<space>.<column>_ari, _purity, ... (the cluster metrics' keys)
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: cluster_metrics
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- train
# The encoder and its input normalisation are one product (docs/encoder.md), written together by
# every training run to 06_models (the latest pair, read by embed) and logged to MLflow under
# model/ (every run's pair; load an older one with run_id). Not `versioned: true` here: Kedro 1.7
# rejects a versioned dataset inside MlflowArtifactDataset (VersionAlreadyExistsError, the inner
# dataset gets its own save version); TorchModelDataset itself supports versioning.
encoder_normalisation:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.stamps.StampedJSONDataset
    filepath: ${globals:data_root}/06_models/encoder_normalisation.json
    fitted_with:
      - ${globals:data_root}/06_models/encoder_model.pt
  artifact_path: model
  metadata:
    kedro-viz:
      layer: models

encoder_model:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.torch_model.TorchModelDataset
    filepath: ${globals:data_root}/06_models/encoder_model.pt
    fitted_with:
      - ${globals:data_root}/06_models/encoder_normalisation.json
  artifact_path: model
  metadata:
    kedro-viz:
      layer: models

training_history:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/training_history.json
  metadata:
    kedro-viz:
      layer: reporting

training_metrics:  # encoder.train_loss, encoder.validation_loss per epoch (step = epoch), encoder.best_epoch ...
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: encoder
  metadata:
    kedro-viz:
      layer: reporting

training_curve:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/training_curve.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

learning_check_report:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/learning_check.json
  metadata:
    kedro-viz:
      layer: reporting

learning_check_metrics:  # learning_check.model_mse, .interpolation_mse, .chunk_mean_mse
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: learning_check
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- embed
embeddings:  # chunk_id + e0..e{d_model-1}, one row per chunk
  type: ped_pipeline.datasets.stamps.StampedParquetDataset
  filepath: ${globals:data_root}/07_model_output/embeddings.parquet
  derived_from:  # the encoder pair that computed them (its fit id and hashes)
    - ${globals:data_root}/06_models/encoder_model.pt
    - ${globals:data_root}/06_models/encoder_normalisation.json
  metadata:
    kedro-viz:
      layer: models

# ---------------------------------------------------------------- evaluation
# Other runs' evaluation_summary.json (globals compare_with), if present. An input of the evaluation
# stage, which writes model_output data: model_output by the layer order rule (docs/architecture.md).
compared_evaluation_summaries:
  type: ped_pipeline.datasets.summaries.SummariesDataset
  filepaths: ${globals:compare_with}
  metadata:
    kedro-viz:
      layer: model_output

table_i:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/table_i.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

table_i_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/table_i.md
  metadata:
    kedro-viz:
      layer: reporting

evaluation_summary:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/evaluation_summary.json
  metadata:
    kedro-viz:
      layer: reporting

evaluation_metrics:  # evaluation_metrics.<method>.conditioned_mean_final_area (the rest: reachability_metrics)
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: evaluation_metrics  # without a prefix kedro-mlflow replaces the dataset, with a warning
  metadata:
    kedro-viz:
      layer: reporting

inclusion_horizon_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/inclusion_vs_horizon.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

inclusion_area_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/inclusion_vs_area.png
    save_args:
      dpi: 120
  metadata:
    kedro-viz:
      layer: reporting

table_i_scenarios_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/table_i_scenarios.png
    save_args:
      dpi: 110
  metadata:
    kedro-viz:
      layer: reporting

scenario_reachable_sets:  # every instance of the Tianjin scenario tracks × method (reachable_sets columns)
  type: ped_pipeline.datasets.atomic.ParquetDataset
  filepath: ${globals:data_root}/07_model_output/scenario_reachable_sets.parquet
  metadata:
    kedro-viz:
      layer: model_output
      preview: false  # array columns (per-step lists): kedro-viz cannot serialise them

tianjin_scenarios:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/tianjin_scenarios.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

tianjin_scenarios_markdown:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/tianjin_scenarios.md
  metadata:
    kedro-viz:
      layer: reporting

tianjin_scenarios_figure:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.MatplotlibDataset
    filepath: ${globals:data_root}/08_reporting/tianjin_scenarios.png
    save_args:
      dpi: 110
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- predictor
predictor:  # what inference needs, one folder (docs/predict.md): the one artifact of the run's MLflow model
  type: ped_pipeline.datasets.predictor.PredictorDataset
  filepath: ${globals:data_root}/07_model_output/predictor
  metadata:
    kedro-viz:
      layer: model_output

default_method_table:  # the default method's choice (docs/predict.md): calibrated mean area per method, inner CV
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/default_method.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- tune (kedro run --pipelines=tune; docs/scale.md)
tune_best_params:  # run: {params: ...}: kedro run --config data/08_reporting/tune_best_params.yml
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.TextDataset
    filepath: ${globals:data_root}/08_reporting/tune_best_params.yml
  metadata:
    kedro-viz:
      layer: reporting

tune_trials:  # one row per trial: status, objective, epochs, error, the searched values
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/tune_trials.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

tune_metrics:  # tune.best_objective, tune.trials_finished, tune.trials_failed on the parent run
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: tune
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- nested_selection (docs/calibration.md)
# kedro run --pipelines=nested_selection: leave-one-intersection-out, the setting chosen on the others.
nested_selection_table:  # one row per held-out intersection x method x level: chosen setting, n, coverage, mean area, ratio to the box, intervals
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/nested_selection.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

nested_selection_candidates:  # one row per held-out intersection x candidate: its values, objective (m²), chosen
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/nested_selection_candidates.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

nested_selection_metrics:  # nested.<intersection>.default.{coverage,mean_area,ratio_to_box,n}_<level>
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
  prefix: nested
  metadata:
    kedro-viz:
      layer: reporting

# ---------------------------------------------------------------- replay (docs/predict.md, "Replay")
# kedro run --pipelines=replay: one recording replayed through the predictor, tick by tick.
replay_latency:  # one row per 10 Hz tick: pedestrians, predicted, short_past, wall_ms, cpu_ms, over_budget, ...
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.CSVDataset
    filepath: ${globals:data_root}/08_reporting/replay/replay_latency.csv
    save_args:
      index: false
  metadata:
    kedro-viz:
      layer: reporting

replay_summary:  # p50 / p95 / max latency, ticks over the budget, deadline fallbacks, what was replayed
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: ped_pipeline.datasets.atomic.JSONDataset
    filepath: ${globals:data_root}/08_reporting/replay/replay_summary.json
  metadata:
    kedro-viz:
      layer: reporting

replay_figure:  # the animation with a time slider; kedro viz previews it
  type: plotly.JSONDataset
  filepath: ${globals:data_root}/08_reporting/replay/replay_figure.json
  metadata:
    kedro-viz:
      layer: reporting

replay_html:  # the same figure, standalone (plotly.js inlined)
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: plotly.HTMLDataset
    filepath: ${globals:data_root}/08_reporting/replay/replay.html
    save_args:
      auto_play: false
  metadata:
    kedro-viz:
      layer: reporting

replay_gif:  # one frame per tick, 10 frames per second
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: pillow.ImageDataset
    filepath: ${globals:data_root}/08_reporting/replay/replay.gif
    save_args:
      save_all: true
      duration: 100
      loop: 0
  metadata:
    kedro-viz:
      layer: reporting
