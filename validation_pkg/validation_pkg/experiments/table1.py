"""
The paper's Table I: contour area against zoom distance, under erosion and dilation.

The paper zoomed its camera to 140, 120 and 70 cm and reported the band's raw contour area
after erosion and after dilation (91 / 91, 98.5 / 98, 125.5 / 126.5 px): the raw area grows as
the camera comes closer, which is why stage 2 draws a Virtual Rotating Bounding Rectangle of
constant pixel size. Here the ECM's insertion moves the endoscope along its axis, the
instrument holds its pose, and each distance is rendered by the simulator and measured with
the tracker's own stage 1 (HSV threshold, clean-up, contours, area threshold). With a JPEG
quality, each frame first goes through the compressed transport as a recorded frame does:
encoded as sim_node publishes it, decoded by the tracker's own `decode_compressed`.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, replace
import io
from pathlib import Path
from typing import Callable, Sequence

from common_pkg import contract
from common_pkg.output_files import write_text_atomic
import numpy as np
from sim_pkg.compressed_image import encode_jpeg, JPEG_FORMAT
from sim_pkg.errors import SimError
from sim_pkg.scenario import load_scenario
from sim_pkg.simulator import Simulator
from tracker_pkg.compressed_image import decode_compressed
from tracker_pkg.core.segmentation import clean_mask, find_blobs, rgb_to_hsv, threshold_hsv
from tracker_pkg.core.tracker import TrackerConfig
from validation_pkg.errors import ValidationError

# Table I of the paper: (zoom distance cm, area after erosion px, area after dilation px).
PAPER_TABLE1 = ((140.0, 91.0, 91.0), (120.0, 98.5, 98.0), (70.0, 125.5, 126.5))
DEFAULT_INSERTIONS_M = (0.0, 0.03, 0.06, 0.09)
TABLE1_FILES = ('table1.md', 'table1.csv')
FILTERS = ('none', 'erode', 'dilate')


class Table1Error(ValidationError):
    """Table I cannot be made (band not in view, bad insertion values)."""


@dataclass(frozen=True)
class Table1Row:
    """One zoom distance: the raw band areas under each filter and the constant V-RBR area."""

    ecm_insertion_m: float
    distance_cm: float
    area_px: dict[str, float]
    vrbr_area_px: float


def measure_areas(rgb: np.ndarray, kernel_px: int, iterations: int,
                  min_area_px: float) -> dict[str, float]:
    """Return the band's largest contour area for each filter of FILTERS."""
    mask = threshold_hsv(rgb_to_hsv(rgb), TrackerConfig().band_hsv)
    areas = {}
    for op in FILTERS:
        blobs = find_blobs(clean_mask(mask, op, kernel_px, iterations), min_area_px)
        areas[op] = blobs[0].area_px if blobs else 0.0
    return areas


def check_insertions(insertions_m: Sequence[float]) -> None:
    """Refuse no insertion or one outside the ECM's joint range (NaN included)."""
    if not insertions_m:
        raise Table1Error('no insertion values given')
    for q in insertions_m:
        if not 0.0 <= q <= 0.255:
            raise Table1Error(f'ECM insertion {q} m is outside the joint range 0..0.255 m')


def make_table1(insertions_m: Sequence[float] = DEFAULT_INSERTIONS_M, kernel_px: int = 3,
                iterations: int = 1, scenario_name: str = contract.DEFAULT_SCENARIO,
                progress: Callable[[int, int], None] | None = None,
                jpeg_quality: int | None = None) -> list[Table1Row]:
    """
    Render the instrument at each ECM insertion and measure the band's areas.

    :param insertions_m: ECM insertion values (m, 0..0.255); larger is closer.
    :param kernel_px: side of the square erosion / dilation element.
    :param iterations: erosion / dilation iterations.
    :param jpeg_quality: measure each frame after a JPEG round trip at this quality (1..100)
        as image_transport's compressed transport delivers it; None: the raw frame.
    """
    check_insertions(insertions_m)
    if jpeg_quality is not None and not 1 <= jpeg_quality <= 100:
        raise Table1Error(f'JPEG quality {jpeg_quality} is outside 1..100')
    config = TrackerConfig()
    vrbr_area = config.vm_length_px * config.vm_width_px
    rows = []
    try:
        base = load_scenario(scenario_name)
        for i, q in enumerate(insertions_m):
            scenario = base.with_overrides(ecm=replace(base.ecm, insertion=float(q)))
            with Simulator(scenario) as sim:
                rgb, _ = sim.render()
                if jpeg_quality is not None:
                    rgb = decode_compressed(JPEG_FORMAT, encode_jpeg(rgb, jpeg_quality))
                distance_m = float(np.linalg.norm(sim.site_in_camera(contract.MARKER_SITE)[:3, 3]))
            areas = measure_areas(rgb, kernel_px, iterations, config.min_area_px)
            if areas['none'] <= 0.0:
                raise Table1Error(f'the band is not in view at ECM insertion {q} m')
            rows.append(Table1Row(float(q), distance_m * 100.0, areas, vrbr_area))
            if progress is not None:
                progress(i + 1, len(insertions_m))
    except SimError as err:
        raise Table1Error(str(err)) from None
    rows.sort(key=lambda r: -r.distance_cm)
    return rows


def _paper_row(index: int, count: int) -> tuple[float, float, float] | None:
    """Pair our rows (far to near) with the paper's three (far, middle, near)."""
    if count < 3:
        return PAPER_TABLE1[index] if index < 3 else None
    if index == 0:
        return PAPER_TABLE1[0]
    if index == count - 1:
        return PAPER_TABLE1[2]
    return PAPER_TABLE1[1] if index == 1 else None


def table1_markdown(rows: Sequence[Table1Row]) -> str:
    """Format Table I in Markdown with the paper's numbers beside ours."""
    lines = [
        '| distance (cm) | raw area (px) | after erosion (px) | after dilation (px) '
        '| V-RBR area (px) | paper: distance (cm) | paper: erosion (px) '
        '| paper: dilation (px) |',
        '|---:|---:|---:|---:|---:|---:|---:|---:|',
    ]
    for i, row in enumerate(rows):
        paper = _paper_row(i, len(rows))
        paper_cells = (f'{paper[0]:.0f} | {paper[1]:.1f} | {paper[2]:.1f}' if paper
                       else ' |  | ')
        lines.append(f'| {row.distance_cm:.1f} | {row.area_px["none"]:.1f} | '
                     f'{row.area_px["erode"]:.1f} | {row.area_px["dilate"]:.1f} | '
                     f'{row.vrbr_area_px:.0f} | {paper_cells} |')
    growth = rows[-1].area_px['none'] / rows[0].area_px['none'] if rows else float('nan')
    paper_growth = PAPER_TABLE1[2][1] / PAPER_TABLE1[0][1]
    lines += ['', f'Raw area, nearest over farthest: {growth:.2f}x here, '
              f'{paper_growth:.2f}x in the paper; the V-RBR area stays constant.']
    return '\n'.join(lines) + '\n'


def table1_csv(rows: Sequence[Table1Row]) -> str:
    """Format Table I as CSV (one row per distance, the paper's values where paired)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(['ecm_insertion_m', 'distance_cm', 'area_raw_px', 'area_eroded_px',
                     'area_dilated_px', 'vrbr_area_px', 'paper_distance_cm',
                     'paper_area_eroded_px', 'paper_area_dilated_px'])
    for i, row in enumerate(rows):
        paper = _paper_row(i, len(rows)) or ('', '', '')
        writer.writerow([f'{row.ecm_insertion_m:.4f}', f'{row.distance_cm:.2f}',
                         f'{row.area_px["none"]:.1f}', f'{row.area_px["erode"]:.1f}',
                         f'{row.area_px["dilate"]:.1f}', f'{row.vrbr_area_px:.1f}', *paper])
    return out.getvalue()


def write_table1(rows: Sequence[Table1Row], out_dir: Path) -> tuple[Path, Path]:
    """Write table1.md and table1.csv into out_dir; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md, csv_path = (out_dir / name for name in TABLE1_FILES)
    # Each file whole or not at all (temporary file, then a rename): a kill leaves no half.
    write_text_atomic(md, '# Table I: contour area against zoom distance\n\n'
                      + table1_markdown(rows))
    write_text_atomic(csv_path, table1_csv(rows))
    return md, csv_path
