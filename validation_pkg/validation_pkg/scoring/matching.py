"""
The one matching step of a recording, shared by the scorer and calibration.

One sample per stamp (the last received), estimates paired with truth samples by stamp
(`association.associate`), and both seen in the image through K (`image_samples`). The scorer
scores what this returns; calibration fits on it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from validation_pkg.scoring.association import associate, last_per_stamp
from validation_pkg.scoring.bag_input import PoseSeries, ScoringInputs
from validation_pkg.scoring.image_samples import estimate_image_samples, truth_image_samples


@dataclass
class MatchedSamples:
    """De-duplicated series, their pairing by stamp and their image-plane view."""

    truth: PoseSeries                        # one sample per stamp, sorted by stamp
    estimate: PoseSeries                     # one sample per stamp, sorted by stamp
    duplicate_truth: int                     # samples replaced by a later one, same stamp
    duplicate_estimate: int
    estimate_index: NDArray[np.int64]        # pairs: estimate[i] <-> truth[j]
    truth_index: NDArray[np.int64]
    truth_uv: NDArray[np.float64]            # (len(truth), 2) pixels through K
    truth_angle: NDArray[np.float64]         # (len(truth),) in-image angle (deg), NaN: none
    truth_rot: NDArray[np.float64]           # (len(truth), 3, 3)
    est_uv: NDArray[np.float64]              # (len(estimate), 2)
    est_angle: NDArray[np.float64]           # (len(estimate),)

    def valid_pairs(self) -> NDArray[np.bool_]:
        """Return which pairs have both poses in front of the camera with an in-image angle."""
        ei, ti = self.estimate_index, self.truth_index
        return (np.all(np.isfinite(self.truth_uv[ti]), axis=1) & np.isfinite(self.truth_angle[ti])
                & np.all(np.isfinite(self.est_uv[ei]), axis=1) & np.isfinite(self.est_angle[ei]))


def match_samples(inputs: ScoringInputs, tolerance_ns: int = 0) -> MatchedSamples:
    """
    De-duplicate per stamp, pair estimates with truth by stamp and project both through K.

    :param inputs: what the recording holds (`bag_input.read_scoring_inputs`).
    :param tolerance_ns: 0 pairs exact stamps only; else the nearest truth within it.
    """
    truth = inputs.truth.take(last_per_stamp(inputs.truth.t_ns))
    estimate = inputs.estimate.take(last_per_stamp(inputs.estimate.t_ns))
    ei, ti = associate(estimate.t_ns, truth.t_ns, tolerance_ns)
    k = inputs.k_matrix
    truth_uv, truth_angle, truth_rot = truth_image_samples(k, truth.xyz_m, truth.quat_wxyz)
    est_uv, est_angle = estimate_image_samples(
        k, estimate.xyz_m, estimate.quat_wxyz,
        shaft_axis=inputs.estimate_orientation == 'shaft_axis')
    return MatchedSamples(
        truth=truth, estimate=estimate,
        duplicate_truth=len(inputs.truth) - len(truth),
        duplicate_estimate=len(inputs.estimate) - len(estimate),
        estimate_index=ei, truth_index=ti, truth_uv=truth_uv, truth_angle=truth_angle,
        truth_rot=truth_rot, est_uv=est_uv, est_angle=est_angle)
