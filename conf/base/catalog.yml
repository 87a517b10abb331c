# Datasets, grouped by pipeline, placed in Kedro's layer folders (01_raw ... 08_reporting).
# Paths sit below ${globals:data_root}, so each environment keeps its own data.

# ---------------------------------------------------------------- data_processing
raw_recordings:
  type: ped_pipeline.datasets.recordings.RecordingsDataset
  path: ${runtime_params:raw_dir,${globals:data_root}/01_raw/demo}
  filename_suffix: ${raw_track_suffix:${runtime_params:raw_format,sind}}
  metadata:
    kedro-viz:
      layer: raw

ingested_tracks:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/02_intermediate/ingested_tracks.parquet
  metadata:
    kedro-viz:
      layer: intermediate

tracks:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/03_primary/tracks.parquet
  metadata:
    kedro-viz:
      layer: primary

chunks:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/chunks.parquet
  metadata:
    kedro-viz:
      layer: model_input

track_split:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/05_model_input/track_split.parquet
  metadata:
    kedro-viz:
      layer: model_input

quarantine:
  type: pandas.ParquetDataset
  filepath: ${globals:data_root}/08_reporting/quarantine.parquet
  metadata:
    kedro-viz:
      layer: reporting

data_processing_report:
  type: kedro_mlflow.io.artifacts.MlflowArtifactDataset
  dataset:
    type: json.JSONDataset
    filepath: ${globals:data_root}/08_reporting/data_processing_report.json
  metadata:
    kedro-viz:
      layer: reporting

data_processing_metrics:
  type: kedro_mlflow.io.metrics.MlflowMetricsHistoryDataset
