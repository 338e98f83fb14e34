"""
Scores of several instruments in one recording: each on its own, together, and their swaps.

A recording of a bimanual scenario holds, per instrument N, its truth
(``/N/truth/marker_pose``, ``/N/truth/marker_mask``) and the tracker's estimates
(``/N/tracker/marker_pose``, ``/N/tracker/status``). Each instrument is scored as a one-instrument
recording is (its Table III, errors and detection block, with its own mask: false detections
on frames where its band is fully hidden, missed detections on visible frames); the figures
of every instrument pooled give Table III together; and the identities are checked:

- an **identity swap** is an estimate of one instrument that lies on the other's truth
  (within the detection's correct radius, 10 px, of the other's centre projected through K)
  and not on its own (farther than that from its own centre). Where the two centres are
  within the radius of each other an estimate is on both and never a swap.

score_bag adds the block as ``instruments`` to score.json (the one-instrument keys stay as
they are, PSM1's), a section to report.md, each other instrument's own outputs in a folder
named after it, and ``plot_instruments.png``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from bag_pkg.errors import BagError
from bag_pkg.reader import BagReader
from common_pkg.contract import (PSM, PSM2, tracker_pose_topic, tracker_status_topic,
                                 truth_marker_mask_topic, truth_marker_pose_topic)
import numpy as np
from numpy.typing import ArrayLike, NDArray
from validation_pkg.scoring.bag_input import Topics
from validation_pkg.scoring.detection import DetectionThresholds
from validation_pkg.scoring.evaluate import MatchedSeries
from validation_pkg.scoring.metrics import r2_percent

# The instruments another than PSM1 may be, in the order they are scored.
OTHER_INSTRUMENTS = (PSM2,)
SWAP_RADIUS_PX = DetectionThresholds().correct_px


def instrument_topics(name: str, base: Topics = Topics()) -> Topics:
    """Return the scorer's topics of one instrument (camera topics: base's)."""
    return Topics(image=base.image, camera_info=base.camera_info,
                  truth=truth_marker_pose_topic(name), estimate=tracker_pose_topic(name),
                  mask=truth_marker_mask_topic(name), status=tracker_status_topic(name))


def instruments_in_bag(path: str | Path) -> list[str]:
    """Return PSM1 and every other instrument whose truth and estimates the bag holds."""
    try:
        with BagReader(path) as reader:
            topics = reader.topics
    except BagError:
        return [PSM]
    return [PSM] + [n for n in OTHER_INSTRUMENTS
                    if truth_marker_pose_topic(n) in topics and tracker_pose_topic(n) in topics]


@dataclass(frozen=True)
class TruthTrack:
    """One instrument's truth centre in pixels at every truth stamp."""

    t_ns: NDArray[np.int64]
    uv: NDArray[np.float64]


def truth_track(series: MatchedSeries) -> TruthTrack:
    """Return every truth sample of a scored series with its stamp in ns."""
    # truth_all_t_s counts from the first truth stamp; the matched frames give that origin.
    if series.t_ns.size:
        t0 = int(series.t_ns[0]) - int(round(float(series.t_s[0]) * 1e9))
    else:
        t0 = 0
    t_ns = t0 + np.round(np.asarray(series.truth_all_t_s) * 1e9).astype(np.int64)
    return TruthTrack(t_ns=t_ns, uv=np.asarray(series.truth_all_uv, dtype=np.float64))


def _at(track: TruthTrack, t_ns: NDArray[np.int64], tol_ns: int) -> NDArray[np.float64]:
    """Return the track's centre at each stamp (NaN where no truth is within tol_ns)."""
    out = np.full((t_ns.size, 2), np.nan)
    if track.t_ns.size == 0 or t_ns.size == 0:
        return out
    order = np.argsort(track.t_ns)
    ts, uv = track.t_ns[order], track.uv[order]
    i = np.clip(np.searchsorted(ts, t_ns), 1, ts.size - 1) if ts.size > 1 else np.zeros(
        t_ns.size, np.int64)
    if ts.size > 1:
        left = i - 1
        i = np.where(np.abs(ts[left] - t_ns) <= np.abs(ts[i] - t_ns), left, i)
    ok = np.abs(ts[i] - t_ns) <= tol_ns
    out[ok] = uv[i[ok]]
    return out


def count_swaps(est_t_ns: ArrayLike, est_uv: ArrayLike, own: TruthTrack, other: TruthTrack,
                radius_px: float = SWAP_RADIUS_PX, tol_ns: int = 1_000_000
                ) -> NDArray[np.int64]:
    """
    Return the stamps of the estimates that lie on the other's truth and not on their own.

    An estimate is on a truth when within radius_px of its centre; a frame without the
    other's truth cannot be a swap, one without its own truth is judged on the other's alone.
    """
    t = np.asarray(est_t_ns, dtype=np.int64).ravel()
    uv = np.asarray(est_uv, dtype=np.float64).reshape(-1, 2)
    own_uv, other_uv = _at(own, t, tol_ns), _at(other, t, tol_ns)
    d_own = np.hypot(*(uv - own_uv).T)
    d_other = np.hypot(*(uv - other_uv).T)
    on_other = np.isfinite(d_other) & (d_other <= radius_px)
    off_own = ~np.isfinite(d_own) | (d_own > radius_px)
    return t[on_other & off_own]


def _pooled_r2(series: Sequence[MatchedSeries]) -> dict[str, float | None]:
    def r2(truth: list[NDArray], est: list[NDArray]) -> float | None:
        if not truth or sum(a.size for a in truth) < 2:
            return None
        value = r2_percent(np.concatenate(truth), np.concatenate(est))
        return None if not np.isfinite(value) else float(value)

    out = {'x': r2([s.truth_uv[:, 0] for s in series], [s.est_uv[:, 0] for s in series]),
           'y': r2([s.truth_uv[:, 1] for s in series], [s.est_uv[:, 1] for s in series]),
           'angle': r2([s.truth_angle for s in series], [s.est_angle for s in series])}
    values = [v for v in out.values() if v is not None]
    out['overall'] = float(np.mean(values)) if len(values) == 3 else None
    return out


def _summary(scores: dict[str, Any]) -> dict[str, Any]:
    """Return one instrument's figures of the instruments block."""
    det = scores.get('detection') or {}
    visible = (det.get('accuracy_by_visibility') or {}).get('visible') or {}
    frames = det.get('frames') or {}
    return {
        'r2_percent': scores.get('r2_percent'),
        'r2_percent_visible': visible.get('r2_percent'),
        'rmse': {k: (scores.get('rmse') or {}).get(k) for k in ('position_px', 'angle_deg')},
        'frames': scores.get('frames'),
        'visibility_source': det.get('visibility_source'),
        'frames_visible': frames.get('visible'), 'frames_partial': frames.get('partial'),
        'frames_hidden': frames.get('hidden'),
        'false_detections_hidden': det.get('false_detections_hidden'),
        'missed_visible': det.get('missed_visible'),
        'wrong_detections_visible': det.get('wrong_detections_visible'),
        'precision_percent': det.get('precision_percent'),
        'recall_percent': det.get('recall_percent'),
        'flips_visible': det.get('flips_visible'),
    }


def instruments_block(names: Sequence[str], scores: Sequence[dict[str, Any]],
                      series: Sequence[MatchedSeries], out_dirs: Sequence[str | None]
                      ) -> dict[str, Any]:
    """Return score.json's instruments block from each instrument's scores and series."""
    tracks = [truth_track(s) for s in series]
    per: dict[str, Any] = {}
    swaps: dict[str, Any] = {}
    for i, name in enumerate(names):
        per[name] = _summary(scores[i])
        per[name]['outputs'] = out_dirs[i]
        for j, other in enumerate(names):
            if j == i:
                continue
            stamps = count_swaps(series[i].t_ns, series[i].est_uv, tracks[i], tracks[j])
            swaps[f'{name}_on_{other}'] = int(stamps.size)
            swaps[f'{name}_on_{other}_first_stamps_ns'] = [int(t) for t in stamps[:10]]
    total = sum(v for k, v in swaps.items() if not k.endswith('_ns'))
    return {
        'names': list(names),
        'per_instrument': per,
        'together': {'r2_percent': _pooled_r2(series),
                     'frames_matched': int(sum(s.t_ns.size for s in series))},
        'identity_swaps': {'total': total, 'radius_px': SWAP_RADIUS_PX, **swaps},
        'false_detections_hidden_total': sum(int(p['false_detections_hidden'] or 0)
                                             for p in per.values()),
        'missed_visible_total': sum(int(p['missed_visible'] or 0) for p in per.values()),
    }


def _n(value: Any, fmt: str = '.2f') -> str:
    return '-' if value is None else format(value, fmt)


def report_section(block: dict[str, Any]) -> list[str]:
    """Return report.md's lines for the instruments block."""
    lines = ['', '## Instruments', '',
             'Each instrument scored on its own truth, mask and estimates (PSM1: the tables '
             'above), all of them pooled, and the identity swaps (an estimate within '
             f'{block["identity_swaps"]["radius_px"]:g} px of the other\'s truth and not of '
             'its own).', '',
             '| instrument | R^2 x / y / angle (%) | same, band at least half visible | '
             'RMSE (px) | estimates on hidden frames | missed visible | recall (%) |',
             '|---|---|---|---|---|---|---|']
    for name, p in block['per_instrument'].items():
        r, rv = p['r2_percent'] or {}, p['r2_percent_visible'] or {}
        lines.append(
            f'| {name} | {_n(r.get("x"))} / {_n(r.get("y"))} / {_n(r.get("angle"))} | '
            f'{_n(rv.get("x"))} / {_n(rv.get("y"))} / {_n(rv.get("angle"))} | '
            f'{_n(p["rmse"].get("position_px"))} | {p["false_detections_hidden"]} | '
            f'{p["missed_visible"]} | {_n(p["recall_percent"], ".1f")} |')
    t = block['together']['r2_percent']
    lines.append(f'| together | {_n(t["x"])} / {_n(t["y"])} / {_n(t["angle"])} | | | '
                 f'{block["false_detections_hidden_total"]} | {block["missed_visible_total"]} '
                 '| |')
    s = block['identity_swaps']
    pairs = ', '.join(f'{k.replace("_on_", " on ")}: {v}' for k, v in s.items()
                      if '_on_' in k and not k.endswith('_ns'))
    lines += ['', f'Identity swaps: {s["total"]} ({pairs}).', '',
              '![instruments](plot_instruments.png)']
    return lines


def write_instruments_plot(path: Path, names: Sequence[str], series: Sequence[MatchedSeries],
                           image_size: tuple[int, int] | None) -> Path:
    """Write the image-plane paths and x, y over time of every instrument, truth and estimate."""
    # matplotlib only when plotting (see score.py: it triples score_bag's start-up).
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    colours = ('tab:green', 'tab:blue', 'tab:orange')
    for k, (name, s) in enumerate(zip(names, series)):
        c = colours[k % len(colours)]
        axes[0].plot(s.truth_all_uv[:, 0], s.truth_all_uv[:, 1], '-', color=c, lw=1,
                     label=f'{name} truth')
        axes[0].plot(s.est_uv[:, 0], s.est_uv[:, 1], '.', color=c, ms=2, alpha=0.6,
                     label=f'{name} estimate')
        for ax, col, axis in ((axes[1], 0, 'x'), (axes[2], 1, 'y')):
            ax.plot(s.truth_all_t_s, s.truth_all_uv[:, col], '-', color=c, lw=1,
                    label=f'{name} truth')
            ax.plot(s.t_s, s.est_uv[:, col], '.', color=c, ms=2, alpha=0.6,
                    label=f'{name} estimate')
            ax.set_xlabel('t (s)')
            ax.set_ylabel(f'{axis} (px)')
    axes[0].set_xlabel('x (px)')
    axes[0].set_ylabel('y (px)')
    if image_size is not None:
        axes[0].set_xlim(0, image_size[0])
        axes[0].set_ylim(image_size[1], 0)
    else:
        axes[0].invert_yaxis()
    axes[0].set_title('image plane')
    axes[1].set_title('x over time')
    axes[2].set_title('y over time')
    axes[0].legend(fontsize=7, loc='best')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def score_other_instruments(path: str | Path, scores: dict[str, Any], series: MatchedSeries,
                            options: Any, out_dir: str | Path | None,
                            image_size: tuple[int, int] | None,
                            score_fn: Callable[..., Any]) -> dict[str, Any] | None:
    """
    Return the instruments block of a recording with more than PSM1 (None: PSM1 alone).

    PSM1's figures are the ones already computed (scores, series); every other instrument is
    scored by score_fn (score_bag) on its own topics, into out_dir/<name>/ when out_dir is
    given, and the plot of all of them is written there (options.plots).
    """
    names = instruments_in_bag(path)
    if len(names) < 2:
        return None
    all_scores, all_series, dirs = [scores], [series], [str(out_dir) if out_dir else None]
    for name in names[1:]:
        sub = Path(out_dir) / name if out_dir is not None else None
        result = score_fn(path, sub, options, instrument_topics(name))
        all_scores.append(result.scores)
        all_series.append(result.evaluation.series)
        dirs.append(str(sub) if sub is not None else None)
    block = instruments_block(names, all_scores, all_series, dirs)
    if out_dir is not None and getattr(options, 'plots', False):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        plot = write_instruments_plot(Path(out_dir) / 'plot_instruments.png', names,
                                      all_series, image_size)
        block['plot'] = str(plot)
    return block


def append_report_section(report_md: Path, block: dict[str, Any]) -> None:
    """Append the instruments section to a written report.md."""
    with open(report_md, 'a', encoding='utf-8') as f:
        f.write('\n'.join(report_section(block)) + '\n')


__all__ = ['append_report_section', 'count_swaps', 'instrument_topics', 'instruments_block',
           'instruments_in_bag', 'score_other_instruments',
           'OTHER_INSTRUMENTS', 'report_section', 'truth_track', 'TruthTrack',
           'write_instruments_plot']
