"""Errors caused by the user's input or parameters: plain exceptions (the core imports no click).

Raise a :class:`UserError` with a message that names the file, row or parameter and says what to do.
Only the command lines turn it into click's one line ``Error: <message>`` with exit code 1 instead
of a traceback: Kedro's (``kedro run``, ``ped-pipeline``) through the project's hooks
(:mod:`ped_pipeline.hooks.user_errors`), and ``ped-pipeline predict`` (:mod:`ped_pipeline.predict.cli`).
"""

from __future__ import annotations


class UserError(ValueError):
    """A problem the user can fix: bad input data, a bad parameter, a missing dataset."""

    # ``message`` and ``format_message()`` as click's ``ClickException`` (which this error was) has
    # them: code and tests that read them keep working.
    @property
    def message(self) -> str:
        return str(self)

    def format_message(self) -> str:
        return self.message
