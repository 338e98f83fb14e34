"""
The stereo endoscope: the scenario key ``camera.stereo``, the eyes' placement, their P.

Pure data and numpy (no MuJoCo, no ROS). Two parallel, rectified pinhole cameras in the
endoscope's tip, with the mono camera's orientation and intrinsics: the left at -baseline/2
and the right at +baseline/2 along the mono camera's optical x axis, so that the mono camera
is the pair's midpoint. The model file holds both eyes at ``DEFAULT_STEREO_BASELINE_M``;
another baseline moves them when the model is loaded (the simulator sets the cameras' and the
sites' positions, the truth model its frames' placements), both through `eye_offset_m`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from common_pkg.contract import DEFAULT_STEREO_BASELINE_M, STEREO_EYES
import numpy as np
from numpy.typing import NDArray
from sim_pkg.errors import ScenarioError
from sim_pkg.scene_config import mapping, number

# A baseline beyond this is no endoscope (the dVRK's 8.5 mm and 12 mm scopes: 3.8-5.5 mm).
MAX_STEREO_BASELINE_M = 0.05
STEREO_KEYS = {'baseline_m'}


@dataclass(frozen=True)
class StereoConfig:
    """A stereo pair's geometry: the distance between the eyes' optical centres (m)."""

    baseline_m: float = DEFAULT_STEREO_BASELINE_M


def parse_stereo(raw: Any, where: str) -> StereoConfig:
    """
    Return the validated ``camera.stereo`` mapping (empty or null: the default baseline).

    :raises ScenarioError: not a mapping, an unknown key, or a baseline out of (0, 0.05] m.
    """
    d = mapping(raw, 'camera.stereo', where, STEREO_KEYS)
    baseline_m = number(d.get('baseline_m', DEFAULT_STEREO_BASELINE_M),
                        'camera.stereo.baseline_m', where, 0.0, MAX_STEREO_BASELINE_M)
    if baseline_m <= 0.0:
        raise ScenarioError(f'{where}: camera.stereo.baseline_m = {baseline_m!r} is out of '
                            f'range (0, {MAX_STEREO_BASELINE_M}]')
    return StereoConfig(baseline_m=baseline_m)


def eye_offset_m(eye: str, baseline_m: float) -> NDArray[np.float64]:
    """Return an eye's optical centre in the mono camera's optical frame (x right, m)."""
    if eye not in STEREO_EYES:
        raise ValueError(f'unknown stereo eye {eye!r} (eyes: {", ".join(STEREO_EYES)})')
    sign = -1.0 if eye == 'left' else 1.0
    return np.array([sign * 0.5 * baseline_m, 0.0, 0.0])


def projection_matrix(k: NDArray[np.float64], eye: str, baseline_m: float
                      ) -> NDArray[np.float64]:
    """
    Return an eye's 3x4 rectified projection P (ROS's stereo convention, left the reference).

    The left eye's P is [K | 0]; the right eye's has Tx = P[0, 3] = -fx * baseline, so that a
    point at depth z in the left optical frame lands in the right image at u - fx * b / z.
    """
    p = np.zeros((3, 4))
    p[:, :3] = k
    if eye == 'right':
        p[0, 3] = -k[0, 0] * baseline_m
    elif eye != 'left':
        raise ValueError(f'unknown stereo eye {eye!r} (eyes: {", ".join(STEREO_EYES)})')
    return p
