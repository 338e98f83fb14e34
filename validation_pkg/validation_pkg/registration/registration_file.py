"""
The registration file: T_cam_rcm in the project's YAML form, and the dVRK console's JSON form.

Project form (``format: camera_registration/1``)::

    parent_frame: ECM_camera_optical
    child_frame: PSM1_rcm
    translation_m: [x, y, z]          # T_parent_child: a point of PSM1_rcm in the camera frame
    quaternion_xyzw: [x, y, z, w]
    matrix: [[...], [...], [...], [0, 0, 0, 1]]
    reprojection_rmse_px: ...
    residual_px: {median, p95, max, inliers, outliers}
    frames_used: ...
    condition_number: ...
    created_utc: ...
    source_bag: ...

Reading takes ``matrix`` when present (it must agree with translation and quaternion), else
translation and quaternion.

The dVRK form is the console's per-arm ``base-frame`` (``console-*.json``, a fixed camera with
no ECM): a ``reference-frame`` name and the 4x4 ``transform`` that maps the arm's base (the
RCM frame of its kinematic chain) into that frame. The dVRK's camera frame is the ISI
convention (x left, y up, z forward, as the surgeon sees it), the optical frame turned by 180
degrees about z, so the transform written is ``diag(-1, -1, 1, 1) @ T_cam_rcm``, as the dVRK's
own camera registration writes its ``-dVRK.json``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import datetime
import json
import math
from pathlib import Path
from typing import Any

from common_pkg import contract
from common_pkg.errors import YamlInputError
from common_pkg.output_files import write_text_atomic
from common_pkg.yaml_io import load_yaml
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.image_geometry import matrix_to_quat_wxyz, quat_wxyz_to_matrix
from validation_pkg.errors import RegistrationError
import yaml

FORMAT = 'camera_registration/1'
PARENT_FRAME = contract.OPTICAL_FRAME
CHILD_FRAME = contract.RCM_SITE
# How far the stored matrix and the stored translation + quaternion may disagree (rounding
# of 9 significant digits in the file is ~1e-9).
AGREEMENT_TOL = 1e-6
# The dVRK's camera frame (x left, y up) from the optical frame (x right, y down).
OPTICAL_TO_DVRK_CAMERA = np.diag([-1.0, -1.0, 1.0, 1.0])
DVRK_REFERENCE_FRAME = 'camera'


@dataclass(frozen=True)
class Registration:
    """A camera registration: T_parent_child and what it was made from."""

    T_cam_rcm: NDArray[np.float64]
    parent_frame: str = PARENT_FRAME
    child_frame: str = CHILD_FRAME
    stats: dict[str, Any] = field(default_factory=dict)


def _check_rigid(t: NDArray[np.float64], source: str) -> None:
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise RegistrationError(f'{source}: the transform must be a finite 4x4 matrix')
    r = t[:3, :3]
    if (np.abs(r @ r.T - np.eye(3)).max() > AGREEMENT_TOL or abs(np.linalg.det(r) - 1.0)
            > AGREEMENT_TOL or np.abs(t[3] - [0, 0, 0, 1]).max() > 0):
        raise RegistrationError(f'{source}: the transform is not a rigid motion (rotation '
                                'not orthonormal with det 1, or last row not 0 0 0 1)')


def _floats(value: Any, n: int, key: str, source: str) -> NDArray[np.float64]:
    try:
        out = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.size != n or not np.all(np.isfinite(out)):
        raise RegistrationError(f'{source}: {key} must be {n} finite numbers')
    return out


def registration_document(reg: Registration) -> dict[str, Any]:
    """Return the project-form mapping of a registration (plain Python types)."""
    t = reg.T_cam_rcm
    w, x, y, z = matrix_to_quat_wxyz(t[:3, :3])
    doc: dict[str, Any] = {
        'format': FORMAT,
        'parent_frame': reg.parent_frame,
        'child_frame': reg.child_frame,
        'translation_m': [float(v) for v in t[:3, 3]],
        'quaternion_xyzw': [float(x), float(y), float(z), float(w)],
        'matrix': [[float(v) for v in row] for row in t],
    }
    doc.update(reg.stats)
    return doc


def write_registration(path: str | Path, reg: Registration) -> None:
    """Write the project-form YAML; :raises RegistrationError: the file cannot be written."""
    _check_rigid(np.asarray(reg.T_cam_rcm, dtype=np.float64), str(path))
    text = ('# Camera registration: T_parent_child maps a point of child_frame into '
            'parent_frame.\n' + yaml.safe_dump(registration_document(reg), sort_keys=False,
                                               default_flow_style=None, width=99))
    _write_text(path, text)


def _write_text(path: str | Path, text: str) -> None:
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(path, text)
    except OSError as exc:
        raise RegistrationError(f'{path}: cannot write: {exc.strerror or exc}') from None


def read_registration(path: str | Path) -> Registration:
    """
    Read a project-form registration file.

    :raises RegistrationError: missing or unreadable file, wrong format, missing or bad
        fields, a transform that is not rigid, matrix and translation + quaternion disagreeing.
    """
    source = str(path)
    try:
        data = load_yaml(path)
    except YamlInputError as exc:
        raise RegistrationError(f'cannot read registration file: {exc}') from None
    if not isinstance(data, dict):
        raise RegistrationError(f'{source}: a registration file is a mapping')
    if data.get('format', FORMAT) != FORMAT:
        raise RegistrationError(f'{source}: format {data.get("format")!r}, expected {FORMAT}')
    for key in ('parent_frame', 'child_frame'):
        if not isinstance(data.get(key), str) or not data[key]:
            raise RegistrationError(f'{source}: {key} must be a frame name')
    pose = None
    if 'translation_m' in data or 'quaternion_xyzw' in data:
        xyz = _floats(data.get('translation_m'), 3, 'translation_m', source)
        q = _floats(data.get('quaternion_xyzw'), 4, 'quaternion_xyzw', source)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise RegistrationError(f'{source}: quaternion_xyzw has norm {norm:.6f}, not 1')
        pose = np.eye(4)
        pose[:3, :3] = quat_wxyz_to_matrix(np.array([q[3], q[0], q[1], q[2]]) / norm)
        pose[:3, 3] = xyz
    matrix = None
    if 'matrix' in data:
        matrix = _floats(data['matrix'], 16, 'matrix', source).reshape(4, 4)
    if matrix is None and pose is None:
        raise RegistrationError(f'{source}: no transform (matrix, or translation_m and '
                                'quaternion_xyzw)')
    t = matrix if matrix is not None else pose
    _check_rigid(t, source)
    if matrix is not None and pose is not None and np.abs(matrix - pose).max() > AGREEMENT_TOL:
        raise RegistrationError(f'{source}: matrix and translation_m + quaternion_xyzw '
                                'disagree')
    stats = {k: v for k, v in data.items()
             if k not in ('format', 'parent_frame', 'child_frame', 'translation_m',
                          'quaternion_xyzw', 'matrix')}
    return Registration(T_cam_rcm=t, parent_frame=data['parent_frame'],
                        child_frame=data['child_frame'], stats=stats)


def dvrk_base_frame(reg: Registration, reference_frame: str) -> dict[str, Any]:
    """Return the dVRK console's ``base-frame`` entry (camera in the dVRK's convention)."""
    t = OPTICAL_TO_DVRK_CAMERA @ reg.T_cam_rcm
    return {'base-frame': {'reference-frame': reference_frame,
                           'transform': [[float(v) for v in row] for row in t]}}


def write_dvrk_json(path: str | Path, reg: Registration, reference_frame: str) -> None:
    """Write the dVRK console's ``base-frame`` JSON of a registration, one row a line."""
    entry = dvrk_base_frame(reg, reference_frame)['base-frame']
    rows = ',\n'.join(f'            {json.dumps(row)}' for row in entry['transform'])
    text = ('{\n    "base-frame": {\n'
            f'        "reference-frame": {json.dumps(entry["reference-frame"])},\n'
            f'        "transform": [\n{rows}\n        ]\n    }}\n}}\n')
    _write_text(path, text)


def utc_now_iso() -> str:
    """Return the current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


def rounded(value: float, digits: int = 6) -> float | None:
    """Return a float rounded for a file, None for NaN."""
    return None if not math.isfinite(value) else round(float(value), digits)
