"""Tests of paper_table1 on frames rendered by the project's simulator."""
import csv
import subprocess
import sys

import pytest
from validation_pkg.experiments.table1 import make_table1, table1_csv, table1_markdown, Table1Error


@pytest.fixture(scope='module')
def rows():
    return make_table1((0.0, 0.04, 0.08))


def test_raw_area_grows_as_the_camera_comes_closer(rows):
    distances = [r.distance_cm for r in rows]
    assert distances == sorted(distances, reverse=True)
    raw = [r.area_px['none'] for r in rows]
    assert raw == sorted(raw) and raw[-1] > 1.5 * raw[0]


def test_erosion_shrinks_and_dilation_grows_the_contour(rows):
    for r in rows:
        assert r.area_px['erode'] < r.area_px['none'] < r.area_px['dilate']


def test_vrbr_area_is_constant(rows):
    assert len({r.vrbr_area_px for r in rows}) == 1


def test_markdown_and_csv_hold_ours_beside_the_papers(rows):
    md = table1_markdown(rows)
    assert '140' in md and '125.5' in md and md.count('\n|') >= 4
    parsed = list(csv.DictReader(table1_csv(rows).splitlines()))
    assert len(parsed) == 3
    assert float(parsed[0]['area_raw_px']) == pytest.approx(rows[0].area_px['none'], abs=0.1)
    assert parsed[0]['paper_distance_cm'] == '140.0'
    assert parsed[-1]['paper_area_dilated_px'] == '126.5'


def test_insertion_out_of_range_is_refused():
    with pytest.raises(Table1Error, match='outside the joint range'):
        make_table1((0.3,))


def test_cli_writes_files_and_fails_with_one_line(tmp_path):
    ok = subprocess.run([sys.executable, '-m', 'validation_pkg.experiments.table1_cli', '--out',
                         str(tmp_path), '--insertions', '0.0', '0.05'],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / 'table1.md').is_file() and (tmp_path / 'table1.csv').is_file()
    bad = subprocess.run([sys.executable, '-m', 'validation_pkg.experiments.table1_cli', '--out',
                          str(tmp_path), '--insertions', '0.5'],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1
    assert 'Traceback' not in bad.stderr
    assert 'outside the joint range' in bad.stderr
