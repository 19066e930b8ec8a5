"""The console package's own error type: one-line messages for the CLIs."""


class ConsoleError(Exception):
    """A refusal or bad input, reported as one line on stderr with exit status 1."""
