# Each environment writes below its own data root and logs to its own MLflow experiment, so runs
# on different data never overwrite each other.
data_root: data
mlflow_experiment: ped_pipeline_demo
