"""Errors that the command line turns into a one-line message and exit code 2."""


class ConfigError(ValueError):
    """Invalid user input: a config field, a command-line argument, a checkpoint path.

    The message is one line that names the field and the allowed values.
    """


class CheckpointError(ConfigError):
    """A checkpoint that is missing, corrupt, or written by another kind of run."""
