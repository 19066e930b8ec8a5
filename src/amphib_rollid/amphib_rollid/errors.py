"""The error type of amphib_rollid.

Every error a user can cause (a file that is not a trial, a bad option, an impossible
window) is raised as :class:`RollIdError` with a one-line message naming the file or the
option and what is wrong, so that the ``rollid`` CLI can print it as one line on stderr and
exit with status 1. Anything else escaping the package is a bug.
"""

from __future__ import annotations


class RollIdError(Exception):
    """A user-caused error of amphib_rollid; ``str(err)`` is one line.

    Parameters
    ----------
    message : str
        What is wrong, naming the file/option (newlines are folded into ``'; '``).
    """

    def __init__(self, message: str) -> None:
        super().__init__(' '.join(str(message).split('\n')).strip())
