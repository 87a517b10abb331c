data_root: data/sind
mlflow_experiment: ped_pipeline_sind
