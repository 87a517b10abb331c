"""The hyperparameter search as Ray Tune trials (docs/scale.md; no Kedro).

Ray is the optional extra ``ray`` (``pip install -e ".[ray]"``): everything here imports it
through :func:`~ped_pipeline.parallel.runtime.require_ray`, which names the extra when it is missing.
The Ray runtime and the reachability map as Ray tasks are :mod:`ped_pipeline.parallel`.
"""
