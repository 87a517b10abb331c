# ETH/UCY (docs/ethucy.md): own data root and MLflow experiment. The raw files are not part of the
# project (licence unclear): put the eight .txt files of the Social-STGCNN repository's
# datasets/raw/all_data in data/ethucy/01_raw, or point at them with --params=raw_dir=<folder>.
data_root: data/ethucy
mlflow_experiment: ped_pipeline_ethucy
raw_dir: data/ethucy/01_raw
