# The paper's and its reference code's choices (docs/paper_environment.md): own data root and MLflow
# experiment, so its outputs never mix with the defaults' (data/, data/sind/).
data_root: data/paper
mlflow_experiment: ped_pipeline_paper
