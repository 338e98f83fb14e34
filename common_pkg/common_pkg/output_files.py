"""
Output files of the command-line tools: never over an input, never over a file by surprise.

- `check_output_dir` refuses an output folder that is an input or inside one (score_bag's
  ``--out`` inside the bag it scores).
- `check_output` refuses an output path that is one of the tool's inputs or lies inside one
  (a bag folder: writing ``bag/metadata.yaml`` or ``bag/bag_0.mcap`` would destroy the
  recording), always; and an existing file unless the user passed ``--force``.
- `write_text_atomic` / `write_bytes_atomic` write a temporary file beside the target, flush
  it to disk and rename it over the target: a reader sees the old file or the new one, never
  half of one, and a full disk leaves the old file in place.
"""
from __future__ import annotations

import os
from pathlib import Path
import tempfile
from typing import Iterable

from common_pkg.errors import ProjectError


class OutputFileError(ProjectError):
    """An output would overwrite an input or an existing file."""


def _resolved(path: str | Path) -> Path:
    return Path(os.path.abspath(os.path.expanduser(str(path))))


def check_output(path: str | Path, inputs: Iterable[str | Path] = (), force: bool = False,
                 option: str = '--out') -> Path:
    """
    Return the output path once it is safe to write.

    :param inputs: the files and folders the tool reads.
    :param force: an existing file that is not an input may be replaced.
    :param option: the option's name, for the message.
    :raises OutputFileError: one line naming the path and why.
    """
    target = _resolved(path)
    for item in inputs:
        source = _resolved(item)
        if target == source or source in target.parents:
            what = 'is' if target == source else 'is inside'
            raise OutputFileError(f'{option} {path} {what} the input {item}: refusing to write '
                                  'over it (choose another path)')
    if target.is_dir():
        raise OutputFileError(f'{option} {path} is a folder: give a file name')
    if target.exists() and not force:
        raise OutputFileError(f'{option} {path} exists already: choose another path, or '
                              '--force to replace it')
    return target


def check_output_dir(path: str | Path, inputs: Iterable[str | Path] = (),
                     option: str = '--out') -> Path:
    """
    Return an output folder once it is neither an input nor inside one, nor a file.

    :raises OutputFileError: one line naming the folder and why.
    """
    target = _resolved(path)
    for item in inputs:
        source = _resolved(item)
        if target == source or source in target.parents:
            what = 'is' if target == source else 'is inside'
            raise OutputFileError(f'{option} {path} {what} the input {item}: refusing to write '
                                  'into it (choose another folder)')
    if target.exists() and not target.is_dir():
        raise OutputFileError(f'{option} {path} is a file, not a folder')
    return target


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write a file through a temporary file beside it and a rename (see the module)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                               dir=str(target.parent))
    try:
        with os.fdopen(fd, 'wb') as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        # mkstemp makes the file private (0600); an output gets the usual mode (umask).
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write UTF-8 text atomically (see `write_bytes_atomic`)."""
    write_bytes_atomic(path, text.encode('utf-8'))
