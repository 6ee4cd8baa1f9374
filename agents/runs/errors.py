"""The one-line error of the agents layer (CLIs print it and exit 2)."""

import importlib.util


class AgentError(Exception):
    """A user-facing error (bad file, mismatching policy...): printed as one line."""


#: how to get the optional dependencies of tuning (Optuna, psycopg)
TUNE_EXTRA = "pip install 'torsioride[tune]'"


def missing_tune_extra() -> str | None:
    """An error message if Optuna (the ``tune`` extra) is not installed, else None."""
    if importlib.util.find_spec("optuna") is None:
        return f"tuning needs Optuna, which the base install leaves out: {TUNE_EXTRA} (the dev install has it)"
    return None
