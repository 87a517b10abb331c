# Logging of a served model (docs/predict.md, "Serving"):
#   KEDRO_LOGGING_CONFIG=conf/logging_serving.yml mlflow models serve -m runs:/<run_id>/reachable_sets_predictor ...
# kedro-mlflow runs the inference pipeline once per request, and Kedro's INFO lines for it (loading,
# running the node, saving: six a request) through the rich console handler cost 10-60 ms a request;
# here Kedro logs warnings only, on a plain stream, and ped_pipeline's own messages stay.
version: 1

disable_existing_loggers: False

formatters:
  simple:
    format: "%(asctime)s - %(name)s - %(levelname)s - %(message)s"

handlers:
  console:
    class: logging.StreamHandler
    level: INFO
    formatter: simple
    stream: ext://sys.stderr

loggers:
  kedro:
    level: WARNING

  ped_pipeline:
    level: INFO

root:
  handlers: [console]
