"""The console package's own error type, and the one way its CLIs report an error.

Every executable of the package (``console``, ``record``, ``replay``, ``recover``) ends a
refused run with one line on stderr, ``<exe>: <message>`` — or ``<exe> <verb>: <message>``
for a verb of ``console`` — and exit status 1, as ``rollid <verb>: ...``, ``tank_test: ...``
and ``sim --batch: ...`` do; argparse's own usage errors keep their exit status 2.
:func:`fail` prints that line; :func:`error_line` builds it.
"""

from __future__ import annotations

import sys


class ConsoleError(Exception):
    """A refusal or bad input, reported as one line on stderr with exit status 1."""


def error_line(prog: str, err: BaseException | str) -> str:
    """``'<prog>: <message>'`` on one line (newlines folded into spaces).

    ``prog`` is the executable, or the executable and its verb (``'console run'``). A
    message that already names the executable (``'console run: ...'``, ``'record: ...'``,
    as many raise sites of the package write them) keeps its own prefix; an ``OSError``
    becomes ``'<file>: <reason>'``, without an empty file name.
    """
    if isinstance(err, OSError) and (err.filename or err.strerror):
        where = f'{err.filename}: ' if err.filename else ''
        text = f'{where}{err.strerror or err}'
    else:
        text = str(err)
    text = ' '.join(part.strip() for part in text.splitlines() if part.strip())
    head, colon, _ = text.partition(':')
    words = head.split()
    if colon and words[:1] == prog.split()[:1] and len(words) <= 2:
        return text                       # '<exe>: ...' or '<exe> <verb>: ...' already
    return f'{prog}: {text}'


def fail(prog: str, err: BaseException | str) -> int:
    """Print :func:`error_line` on stderr; returns the exit status 1."""
    print(error_line(prog, err), file=sys.stderr)
    return 1
