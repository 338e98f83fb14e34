"""
Calibration on a recording: the scorer's matching step, then the paper chain's fits.

The recording is read and matched exactly as the scorer does (`scoring.matching`), so a
calibration and a score of the same bag are made from the same frames.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from validation_pkg.calibration.fit import CalibrationFit, fit_paper_calibration
from validation_pkg.errors import CalibrationFitError, ScoringError
from validation_pkg.scoring.bag_input import read_scoring_inputs
from validation_pkg.scoring.matching import match_samples

CALIBRATION_SOURCES = ('auto', 'estimate', 'truth')


def calibrate_from_bag(path: str | Path, source: str = 'auto', match_tolerance_ms: float = 0.0,
                       show_progress: bool = True) -> CalibrationFit:
    """
    Fit the paper's chain on a recording.

    :param source: image positions to fit from: 'estimate' (the tracker's, as the paper
        calibrates its tracker), 'truth' (the truth projected through K: the camera alone,
        for a recording without a tracker), or 'auto' (estimate when the bag has any).
    :raises CalibrationFitError: unknown source, unreadable bag, too few or degenerate
        samples.
    """
    if source not in CALIBRATION_SOURCES:
        raise CalibrationFitError(f'source must be one of {", ".join(CALIBRATION_SOURCES)}, '
                                  f'got {source!r}')
    try:
        inputs = read_scoring_inputs(path, show_progress=show_progress,
                                     require_estimate=source == 'estimate')
    except ScoringError as exc:
        raise CalibrationFitError(str(exc)) from None
    m = match_samples(inputs, int(round(match_tolerance_ms * 1e6)))
    if source == 'auto':
        source = 'estimate' if len(m.estimate) else 'truth'
    if source == 'truth':
        uv, angle, ti = m.truth_uv, m.truth_angle, np.arange(len(m.truth))
    else:
        if m.estimate_index.size == 0:
            raise CalibrationFitError(f'{path}: no estimate stamp matches a truth stamp')
        ti = m.truth_index
        uv, angle = m.est_uv[m.estimate_index], m.est_angle[m.estimate_index]
    keep = np.all(np.isfinite(uv), axis=1) & np.isfinite(angle)
    fit = fit_paper_calibration(uv[keep], m.truth.xyz_m[ti][keep], m.truth_rot[ti][keep],
                                angle[keep], source=source)
    # The reader's and the input checks' warnings (a truncated or damaged file above all);
    # the image count does not matter here.
    warnings = tuple(w.replace('scored from what could be read',
                               'calibrated from what could be read')
                     for w in inputs.warnings if not w.startswith('no image topic'))
    return replace(fit, warnings=warnings)
