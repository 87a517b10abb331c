# The raw files are ETH/UCY's .txt files unless the command line names another raw_format.
raw_recordings:
  type: ped_pipeline.datasets.recordings.RecordingsDataset
  path: ${runtime_params:raw_dir,${globals:raw_dir,${globals:data_root}/01_raw/demo}}
  filename_suffix: ${raw_track_suffix:${runtime_params:raw_format,ethucy}}
  metadata:
    kedro-viz:
      layer: raw
