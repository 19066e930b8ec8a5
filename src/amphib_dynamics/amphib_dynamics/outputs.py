"""Output paths of the command-line tools, checked before any work starts.

One rule for every file a tool writes (recordings, MT exports, figures, JSON summaries): a
path that cannot be written is refused in one line *before* the run, so a bad path never
costs a run, and a refused re-run never meets a half-written file of the failed one.

- An existing folder is ``is a directory``.
- An existing file is refused (``exists; refusing to overwrite ...``) unless the output is
  a regenerable report (``overwrite=True``: figures, summaries); then it must be writable.
- A missing folder is refused (``folder X does not exist``): a typo in a path does not
  create folders (as root, ``/nonexistent/x.json`` created ``/nonexistent/``). A tool's own
  default location (``out/record/``, ``out/run/``) is created by passing
  ``make_folder=True``.
- Anything else the file system refuses (a read-only folder, ``/proc``) is found by creating
  the file and removing it again at once (``os.access`` says yes to root everywhere).

Pure Python; no ROS.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ['OutputError', 'check_new_file', 'write_error']


class OutputError(ValueError):
    """An output path cannot be written; ``str(err)`` is one line naming it."""


def _why(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


def check_new_file(path: str | os.PathLike[str], what: str = '', *, overwrite: bool = False,
                   make_folder: bool = False, noun: str = 'it') -> Path:
    """Check that ``path`` can be written as a new file (see the module docstring).

    Parameters
    ----------
    path : path
        The output file.
    what : str
        How the user gave it (``'--mt-export'``), put before the path in the message.
    overwrite : bool
        An existing file may be replaced (it must be writable); else it is refused.
    make_folder : bool
        Create a missing folder (for a tool's default location only).
    noun : str
        What is refused in ``exists; refusing to overwrite <noun>``.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        One line: ``'[<what> ]<path>: <why>'``.
    """
    p = Path(path)
    label = f'{what} {p}' if what else str(p)
    if p.is_dir():
        raise OutputError(f'{label}: is a directory')
    if p.exists() or p.is_symlink():
        if not overwrite:
            raise OutputError(f'{label}: exists; refusing to overwrite {noun}')
        try:
            os.close(os.open(p, os.O_WRONLY | os.O_APPEND))   # writable; contents kept
        except OSError as err:
            raise OutputError(f'{label}: cannot write ({_why(err)})') from None
        return p
    parent = p.parent
    if not parent.exists():
        if not make_folder:
            raise OutputError(f'{label}: folder {parent} does not exist')
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OutputError(f'{label}: cannot create folder {parent} ({_why(err)})') from None
    elif not parent.is_dir():
        raise OutputError(f'{label}: {parent} is not a folder')
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        raise OutputError(f'{label}: exists; refusing to overwrite {noun}') from None
    except OSError as err:
        raise OutputError(f'{label}: cannot create ({_why(err)})') from None
    os.close(fd)
    os.unlink(p)
    return p


def write_error(path: str | os.PathLike[str], err: OSError, what: str = '') -> OutputError:
    """One line for a write that failed midway (``/dev/full``, a full disk): the file is
    named (a write error carries no file name: ``[Errno 28] No space left on device``)."""
    label = f'{what} {path}' if what else str(path)
    return OutputError(f'{label}: write failed ({_why(err)})')
