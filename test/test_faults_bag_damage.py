"""
Faults: recordings damaged anywhere, not only cut at the end.

A seeded fuzz flips bytes, overwrites 8-byte fields (in the summary too, where the chunk index
offsets and sizes live) and cuts and pads a small bag; reading it, scoring it and recovering it
may only fail with the project's own errors (BagError, ValidationError), never anything else.
A chunk index whose offset points far outside the file (found by this fuzz: it raised a bare
ValueError from seek) must be a warning in score_bag, calibrate_tracker and retrack_bag; with
the summary's CRC intact, the CRC names the damage first and the file is read linearly.
"""
from __future__ import annotations

import os
from pathlib import Path
import shutil
import struct
import subprocess
import sys

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from bag_pkg.recovery import recover_bag
import numpy as np
import pytest
from validation_pkg.errors import ValidationError
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

BIN = Path(sys.executable).parent
COMMANDS = {
    'score_bag': lambda bag, out: [sys.executable, '-m', 'validation_pkg.scoring.score_cli',
                                   str(bag), '--no-plots', '--out', str(out)],
    'calibrate_tracker': lambda bag, out: [str(BIN / 'calibrate_tracker'), str(bag),
                                           '--out', str(out) + '.yaml'],
    'retrack_bag': lambda bag, out: [str(BIN / 'retrack_bag'), str(bag), str(out),
                                     '--no-progress'],
}


@pytest.fixture(scope='module')
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp('damage') / 'good'
    write_synthetic_bag(path, SyntheticSpec(frames=40, image_payload_size=(16, 12),
                                            chunk_size_bytes=4096))
    return path


def _damaged_copy(good: Path, dst: Path, data: bytes) -> Path:
    shutil.copytree(good, dst)
    next(dst.glob('*.mcap')).write_bytes(data)
    return dst


def _damage(data: bytes, rng: np.random.Generator, kind: int) -> bytes:
    b = bytearray(data)
    if kind == 0:      # a few random bytes anywhere
        for _ in range(int(rng.integers(1, 8))):
            b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
    elif kind == 1:    # an 8-byte field overwritten with noise
        o = int(rng.integers(0, len(b) - 8))
        b[o:o + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
    elif kind == 2:    # 8-byte fields of the summary set to huge values or zero
        for _ in range(int(rng.integers(1, 4))):
            o = int(rng.integers(int(len(b) * 0.6), len(b) - 8))
            b[o:o + 8] = (int(rng.integers(0, 2**63)) * int(rng.integers(0, 2))).to_bytes(
                8, 'little')
    else:              # cut anywhere and padded with noise
        o = int(rng.integers(8, len(b)))
        b = b[:o] + rng.integers(0, 256, int(rng.integers(0, 64)), dtype=np.uint8).tobytes()
    return bytes(b)


def test_random_damage_only_ever_raises_the_projects_errors(good: Path,
                                                            tmp_path: Path) -> None:
    data = next(good.glob('*.mcap')).read_bytes()
    rng = np.random.default_rng(11)
    surprises = []
    for i in range(240):
        bag = _damaged_copy(good, tmp_path / f'b{i}', _damage(data, rng, i % 4))
        for what, call in (('read', lambda: list(BagReader(bag).messages())),
                           ('score inputs', lambda: read_scoring_inputs(bag, show_progress=False)),
                           ('recover', lambda: recover_bag(bag))):
            try:
                call()
            except (BagError, ValidationError):
                pass
            except Exception as exc:  # noqa: BLE001 - what the test looks for
                surprises.append(f'case {i} {what}: {type(exc).__name__}: {exc}')
        shutil.rmtree(bag)
    assert surprises == []


@pytest.mark.parametrize('summary_crc', ['kept', 'zero'])
@pytest.mark.parametrize('tool', sorted(COMMANDS))
def test_chunk_index_pointing_outside_the_file_is_a_warning(good: Path, tmp_path: Path,
                                                            tool: str, summary_crc: str) -> None:
    data = bytearray(next(good.glob('*.mcap')).read_bytes())
    summary_start = struct.unpack('<Q', data[-28:-20])[0]     # from the footer
    with BagReader(good) as reader:
        offsets = [c.offset for c in reader._chunks]
    pos = data.find(struct.pack('<Q', offsets[len(offsets) // 2]), summary_start)
    assert pos > 0, 'chunk index not found in the summary'
    data[pos:pos + 8] = struct.pack('<Q', 2**63 - 5)
    if summary_crc == 'zero':   # a writer without a summary CRC: the index itself is checked
        data[-12:-8] = bytes(4)
    expected = 'damaged index' if summary_crc == 'zero' else 'summary CRC mismatch'
    bag = _damaged_copy(good, tmp_path / 'bag', bytes(data))
    proc = subprocess.run(COMMANDS[tool](bag, tmp_path / 'out'), env=os.environ.copy(),
                          capture_output=True, text=True, timeout=120)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert all(line.startswith(f'{tool}: ') for line in lines), proc.stderr
    if proc.returncode == 0:
        assert any(expected in line for line in lines), proc.stderr
    else:
        assert proc.returncode == 1 and len(lines) == 1, proc.stderr
