"""
Output files of the command-line tools: never over an input, never over a file by surprise.

- `check_output_dir` refuses an output folder that is an input or inside one (score_bag's
  ``--out`` inside the bag it scores).
- `check_output` refuses an output path that is one of the tool's inputs or lies inside one
  (a bag folder: writing ``bag/metadata.yaml`` or ``bag/bag_0.mcap`` would destroy the
  recording), always; and an existing file unless the user passed ``--force``.
- `check_outputs` does the same for every file a tool writes into one folder.
- `check_output_bag` refuses a bag folder to write that is an input, inside one or holds one;
  an existing one needs ``--force``, and only a bag (``metadata.yaml`` and ``.mcap`` files) is
  ever replaced, never another folder.
- `write_text_atomic` / `write_bytes_atomic` write a temporary file beside the target, flush
  it to disk and rename it over the target: a reader sees the old file or the new one, never
  half of one, and a full disk leaves the old file in place. `atomic_path` gives a writer that
  wants a path of its own (matplotlib's ``savefig``) the same, and `atomic_bag_dir` a bag
  writer: the bag is written in a hidden folder beside the target and renamed into place when
  it is finished, so a killed tool leaves no half bag under the output's name (only the
  hidden ``.NAME.partial-*`` folder, which a later run never reads).
"""
from __future__ import annotations

from contextlib import contextmanager
import os
from pathlib import Path
import shutil
import tempfile
from typing import Iterable, Iterator

from common_pkg.errors import ProjectError


class OutputFileError(ProjectError):
    """An output would overwrite an input or an existing file."""


def _resolved(path: str | Path) -> Path:
    return Path(os.path.abspath(os.path.expanduser(str(path))))


def bag_inputs(bag: str | Path) -> list[Path]:
    """Return what a recording argument reads: the path, and its bag folder for an .mcap."""
    path = Path(bag)
    if path.is_file() and (path.parent / 'metadata.yaml').is_file():
        return [path, path.parent]
    return [path]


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


def check_outputs(paths: Iterable[str | Path], inputs: Iterable[str | Path] = (),
                  force: bool = False, option: str = '--out') -> list[Path]:
    """
    Return the output files once each is safe to write (see `check_output`).

    :raises OutputFileError: for the first that is not, naming it.
    """
    sources = list(inputs)
    return [check_output(path, sources, force, option) for path in paths]


BAG_FILE_SUFFIXES = ('.mcap', '.db3', '.yaml')


def check_output_bag(path: str | Path, inputs: Iterable[str | Path] = (), force: bool = False,
                     option: str = 'OUT_BAG') -> Path:
    """
    Return a bag folder to write once it is safe: not an input, not in one, not holding one.

    :param force: an existing bag folder that is not an input may be replaced (only a bag:
        a folder with other files in it is refused even then, since it would be deleted).
    :raises OutputFileError: one line naming the folder and why.
    """
    target = _resolved(path)
    for item in inputs:
        source = _resolved(item)
        if target == source or source in target.parents or target in source.parents:
            what = ('is' if target == source else 'is inside' if source in target.parents
                    else 'holds')
            raise OutputFileError(f'{option} {path} {what} the input {item}: refusing to write '
                                  'over it (choose another path)')
    blocker = next((part for part in reversed(target.parents)
                    if os.path.lexists(part) and not part.is_dir()), None)
    if blocker is not None:
        raise OutputFileError(f'cannot create {option} {path}: {blocker} is not a directory')
    if os.path.lexists(target):
        if not target.is_dir() or target.is_symlink():
            raise OutputFileError(f'{option} {path} exists and is not a bag folder')
        if not force:
            raise OutputFileError(f'{option} {path} exists already: choose another path, or '
                                  '--force to replace it')
        others = sorted(p.name for p in target.iterdir()
                        if not (p.is_file() and p.suffix in BAG_FILE_SUFFIXES))
        if others:
            raise OutputFileError(f'{option} {path} is not a bag folder (it holds '
                                  f'{", ".join(others[:3])}): not replaced, even with --force')
    return target


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """
    Yield a temporary path beside `path` (same suffix); rename it over `path` on success.

    On an exception (a full disk, Ctrl-C) the temporary file is removed and `path` is left as
    it was.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{target.stem}.', suffix=f'.tmp{target.suffix}',
                               dir=str(target.parent))
    os.close(fd)
    try:
        yield Path(tmp)
        _fsync_file(tmp)
        _public_mode(tmp)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


@contextmanager
def atomic_bag_dir(path: str | Path) -> Iterator[Path]:
    """
    Yield where to write the bag folder `path`; move it into place when the block succeeds.

    The bag is written as ``.NAME.partial-XXXX/NAME`` beside `path` (the inner name is the
    bag's, so that its file is ``NAME_0.mcap`` as rosbag2 names it), then renamed to `path`;
    an existing `path` (checked by `check_output_bag`, ``--force``) is replaced only then. On
    an exception the partial folder is removed.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f'.{target.name}.partial-', dir=str(target.parent)))
    try:
        yield work / target.name
        if os.path.lexists(target):
            os.replace(target, work / f'{target.name}.old')
        os.replace(work / target.name, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _fsync_file(path: str | Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _public_mode(path: str | Path) -> None:
    # mkstemp makes the file private (0600); an output gets the usual mode (umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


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
        _public_mode(tmp)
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
