"""
The tracker's filtered output scored beside the raw one, and its covariance checked.

The tracker publishes, per frame, a status (tracked / predicted / lost) with the filter's
image-plane state (u, v, angle; their rates and accelerations) and variances
(`tracker_pkg.estimate_messages`). Here, at the frames matched with the truth:

- R^2 (eq. 33) of the filtered position and angle, and of the filter's own rate and
  acceleration states against the truth's derivatives (the same derivatives the raw output is
  scored against), with the RMSE of position and angle;
- the status counts over every status message;
- the covariance's calibration: the normalised estimation error squared (NEES) of (u, v,
  angle), whose mean is about 3 (its degrees of freedom) for a calibrated covariance, and the
  share of frames inside the 95 % chi-square bound (7.81).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from common_pkg.contract import TRACKER_STATUS_TOPIC
from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from numpy.typing import NDArray
from rclpy.serialization import deserialize_message
from tracker_pkg.core.motion_filter import STATUSES
from tracker_pkg.estimate_messages import parse_status_values
from validation_pkg.scoring.evaluate import MatchedSeries
from validation_pkg.scoring.metrics import r2_percent

NEES_DOF = 3
CHI2_95_3DOF = 7.815
_QUANTITIES = ('x', 'y', 'angle')


def read_status(path: str | Path, topic: str = TRACKER_STATUS_TOPIC
                ) -> tuple[list[dict[str, Any]], int]:
    """
    Return the parsed status messages of a bag (by stamp) and the number of unreadable ones.

    A bag without the topic gives no messages.
    """
    out: list[dict[str, Any]] = []
    bad = 0
    try:
        with BagReader(path) as reader:
            if topic not in reader.topics:
                return [], 0
            for msg in reader.messages(topics=[topic]):
                try:
                    status = deserialize_message(msg.data, DiagnosticStatus)
                    out.append(parse_status_values({kv.key: kv.value for kv in status.values}))
                except Exception:  # a corrupt payload or foreign status: counted, never fatal
                    bad += 1
    except (BagError, OSError):
        return out, bad
    out.sort(key=lambda s: s['stamp_ns'])
    return out, bad


def _state_arrays(status: list[dict[str, Any]]
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Return stamps, the (N, 3, 3) state (rows x y angle) and the (N, 3) variances."""
    keys = (('u_px', 'u_rate_px_s', 'u_acc_px_s2'), ('v_px', 'v_rate_px_s', 'v_acc_px_s2'),
            ('angle_deg', 'angle_rate_deg_s', 'angle_acc_deg_s2'))
    t = np.array([s['stamp_ns'] for s in status], dtype=np.int64)
    x = np.array([[[s[k] for k in row] for row in keys] for s in status],
                 dtype=np.float64).reshape(-1, 3, 3)
    var = np.array([[s['var_u_px2'], s['var_v_px2'], s['var_angle_deg2']] for s in status],
                   dtype=np.float64).reshape(-1, 3)
    return t, x, var


def score_filtered(path: str | Path, series: MatchedSeries,
                   topic: str = TRACKER_STATUS_TOPIC) -> dict[str, Any]:
    """Return the filtered output's scores (JSON-ready); evaluated False without a status."""
    status, bad = read_status(path, topic)
    if not status:
        return {'evaluated': False, 'reason': f'no status messages on {topic}'}
    counts = {name: sum(1 for s in status if s['status'] == name) for name in STATUSES}
    t, x, var = _state_arrays(status)
    index = {int(v): i for i, v in enumerate(t)}
    pick = np.array([index.get(int(v), -1) for v in series.t_ns], dtype=np.int64)
    ok = pick >= 0
    ok[ok] &= np.isfinite(x[pick[ok], 0, 0])
    out: dict[str, Any] = {'evaluated': True, 'topic': topic, 'status_counts': counts,
                           'unreadable': bad, 'frames': int(ok.sum())}
    if ok.sum() < 3:
        out.update(evaluated=False, reason='fewer than 3 matched frames with a filtered state')
        return out
    xs, vs = x[pick[ok]], var[pick[ok]]
    truth = np.stack([series.truth_uv[ok, 0], series.truth_uv[ok, 1], series.truth_angle[ok]],
                     axis=1)
    est = xs[:, :, 0].copy()
    # The filter's angle is unwrapped on its own: bring it next to the truth's.
    est[:, 2] = truth[:, 2] + (est[:, 2] - truth[:, 2] + 180.0) % 360.0 - 180.0
    err = est - truth
    r2 = {q: r2_percent(truth[:, i], est[:, i]) for i, q in enumerate(_QUANTITIES)}
    vel: dict[str, float] = {}
    acc: dict[str, float] = {}
    for i, q in enumerate(_QUANTITIES):
        if q in series.velocity:
            vel[q] = r2_percent(series.velocity[q][0][ok], xs[:, i, 1])
            acc[q] = r2_percent(series.acceleration[q][0][ok], xs[:, i, 2])
    for d in (r2, vel, acc):
        if len(d) == 3:
            d['overall'] = float(np.mean([d[q] for q in _QUANTITIES]))
    nees = np.sum(err * err / np.maximum(vs, 1e-12), axis=1)
    statuses = np.array([status[j]['status'] for j in pick[ok]])
    by_status = {}
    for name in STATUSES:
        sel = statuses == name
        if sel.any():
            by_status[name] = {'frames': int(sel.sum()), 'mean': float(nees[sel].mean())}
    out.update({
        'r2_percent': r2, 'r2_velocity_percent': vel, 'r2_acceleration_percent': acc,
        'rmse': {'x_px': float(np.sqrt(np.mean(err[:, 0] ** 2))),
                 'y_px': float(np.sqrt(np.mean(err[:, 1] ** 2))),
                 'position_px': float(np.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2))),
                 'angle_deg': float(np.sqrt(np.mean(err[:, 2] ** 2)))},
        'nees': {'dof': NEES_DOF, 'mean': float(nees.mean()), 'median': float(np.median(nees)),
                 'within_chi2_95_percent': float(100.0 * np.mean(nees <= CHI2_95_3DOF)),
                 'by_status': by_status},
    })
    return out


def _num(value: Any, fmt: str = '.2f') -> str:
    return format(value, fmt) if isinstance(value, (int, float)) else 'n/a'


def filtered_section(scores: dict[str, Any]) -> list[str]:
    """Return the report's raw-versus-filtered section (markdown lines)."""
    f = scores.get('filtered') or {}
    if not f.get('evaluated'):
        reason = f.get('reason', 'not scored')
        return ['', '## Raw and filtered output', '', f'Filtered output not scored: {reason}.']
    raw = (scores['r2_percent'], scores['r2_velocity_percent'],
           scores['r2_acceleration_percent'])
    fil = (f['r2_percent'], f['r2_velocity_percent'], f['r2_acceleration_percent'])
    rows: list[Sequence[str]] = []
    for q, label in (('x', 'X'), ('y', 'Y'), ('angle', 'rotation'), ('overall', 'overall')):
        rows.append([label] + [_num(d.get(q)) for pair in zip(raw, fil) for d in pair])
    c = f['status_counts']
    nees = f['nees']
    lines = ['', '## Raw and filtered output', '',
             'R^2 (%) of the raw measurement (the pose topic) and of the filter (the status '
             "topic's state: its own rates and accelerations, against the truth's "
             'derivatives):', '']
    lines += ['| | position raw | position filtered | velocity raw | velocity filtered | '
              'acceleration raw | acceleration filtered |', '|---|---|---|---|---|---|---|']
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    lines += ['', f"Statuses: {c.get('tracked', 0)} tracked, {c.get('predicted', 0)} "
              f"predicted, {c.get('lost', 0)} lost. Filtered RMSE: "
              f"{_num(f['rmse']['position_px'], '.3f')} px, "
              f"{_num(f['rmse']['angle_deg'], '.3f')} deg. Covariance: mean NEES "
              f"{_num(nees['mean'])} over {nees['dof']} degrees of freedom (calibrated: about "
              f"{nees['dof']}), {_num(nees['within_chi2_95_percent'], '.1f')} % of the frames "
              'inside the 95 % bound.']
    return lines
