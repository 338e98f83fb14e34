"""Tests of common_pkg.output_files: outputs never over inputs, atomic writes."""
import os
from pathlib import Path

from common_pkg.output_files import (check_output, check_output_dir, OutputFileError,
                                     write_text_atomic)
import pytest


def test_inputs_and_files_inside_an_input_folder_are_refused_even_with_force(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'x')
    for target in (bag / 'bag_0.mcap', bag / 'metadata.yaml', bag):
        with pytest.raises(OutputFileError, match='the input'):
            check_output(target, inputs=[bag], force=True)
    with pytest.raises(OutputFileError, match='is inside the input'):
        check_output_dir(bag / 'scores', inputs=[bag])


def test_an_existing_file_needs_force(tmp_path):
    mine = tmp_path / 'notes.yaml'
    mine.write_text('mine\n')
    with pytest.raises(OutputFileError, match='exists already.*--force'):
        check_output(mine)
    assert check_output(mine, force=True) == mine.resolve()
    assert check_output(tmp_path / 'new.yaml') == (tmp_path / 'new.yaml').resolve()


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    target = tmp_path / 'out.json'
    target.write_text('old\n')
    write_text_atomic(target, 'new\n')
    assert target.read_text() == 'new\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.json']
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_failed_atomic_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / 'out.json'
    target.write_text('old\n')

    def fail(*_args):
        raise OSError(28, 'No space left on device')
    monkeypatch.setattr(os, 'fsync', fail)
    with pytest.raises(OSError):
        write_text_atomic(target, 'new\n')
    assert target.read_text() == 'old\n'
    assert sorted(p.name for p in Path(tmp_path).iterdir()) == ['out.json']
