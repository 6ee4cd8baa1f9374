"""The one-line error of the agents layer (CLIs print it and exit 2)."""


class AgentError(Exception):
    """A user-facing error (bad file, mismatching policy...): printed as one line."""
