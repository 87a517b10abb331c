"""ped_pipeline file for ensuring the package is executable
as `ped-pipeline` and `python -m ped_pipeline`

``ped-pipeline predict …`` is the predictor's command and ``ped-pipeline replay …`` replays a
recording through it (docs/predict.md); anything else is
``kedro run`` with the given arguments, as before.
"""

import sys
from pathlib import Path
from typing import Any


def main(*args, **kwargs) -> Any:
    interactive = hasattr(sys, "ps1")
    kwargs["standalone_mode"] = not interactive
    argv = list(args[0]) if args else sys.argv[1:]
    if argv[:1] == ["predict"]:
        from ped_pipeline.predict.cli import predict_command

        return predict_command.main(argv[1:], prog_name="ped-pipeline predict", **kwargs)
    if argv[:1] == ["replay"]:
        from ped_pipeline.predict.cli import replay_command

        return replay_command.main(argv[1:], prog_name="ped-pipeline replay", **kwargs)

    from kedro.framework.cli.utils import find_run_command
    from kedro.framework.project import configure_project

    package_name = Path(__file__).parent.name
    configure_project(package_name)
    run = find_run_command(package_name)
    return run(*args, **kwargs)


if __name__ == "__main__":
    main()
