"""
Plots of a scored recording (matplotlib, Agg): the paper's Figs 7-9 and an image-plane view.

One figure per quantity (x, y, angle): the estimate over the truth against time, then the
velocity, the acceleration and the error, with lost frames shaded. The derivatives drawn are
the evaluation's own (`MatchedSeries.velocity`, `.acceleration`): the series whose R^2 the
report gives, at the matched frames.

matplotlib is imported by this module only: score_bag imports it when it writes plots.
"""
from __future__ import annotations

from pathlib import Path

from common_pkg.output_files import atomic_path
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402, I100
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from tracker_pkg.core.image_geometry import unwrap_angle_deg  # noqa: E402
from validation_pkg.scoring.evaluate import MatchedSeries  # noqa: E402
from validation_pkg.scoring.metrics import DerivativeOptions, segments  # noqa: E402

TRUTH_COLOUR = '#1f4e79'
ESTIMATE_COLOUR = '#e4572e'
ERROR_COLOUR = '#5b8c3a'
LOST_COLOUR = '#f2c14e'
MAX_SPANS = 300


def _broken(t: NDArray[np.float64], y: NDArray[np.float64], gap_factor: float
            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Insert NaN between runs so that lines are not drawn across gaps."""
    runs = segments(t, gap_factor)
    if len(runs) <= 1:
        return t, y
    ts, ys = [], []
    for run in runs:
        ts += [t[run], [np.nan]]
        ys += [y[run], [np.nan]]
    return np.concatenate(ts[:-1]), np.concatenate(ys[:-1])


def _lost_spans(series: MatchedSeries, gap_factor: float) -> list[tuple[float, float]]:
    lost = series.lost_t_s
    if lost.size == 0:
        return []
    all_t = series.truth_all_t_s
    dt = float(np.median(np.diff(all_t))) if all_t.size > 1 else 0.0
    spans = [(lost[r][0] - dt / 2, lost[r][-1] + dt / 2) for r in segments(lost, gap_factor, dt)]
    if len(spans) > MAX_SPANS:  # too many to draw one by one: merge neighbours
        step = int(np.ceil(len(spans) / MAX_SPANS))
        spans = [(spans[i][0], spans[min(i + step, len(spans)) - 1][1])
                 for i in range(0, len(spans), step)]
    return spans


def _shade(ax: plt.Axes, spans: list[tuple[float, float]], label: bool) -> None:
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=LOST_COLOUR, alpha=0.35, lw=0,
                   label='lost frames' if (label and i == 0) else None)


def _unwrap_finite(angle_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unwrap an angle series, leaving NaN samples as NaN."""
    out = np.full(angle_deg.shape, np.nan)
    ok = np.isfinite(angle_deg)
    if ok.any():
        out[ok] = unwrap_angle_deg(angle_deg[ok])
    return out


def quantity_figure(series: MatchedSeries, quantity: str, path: str | Path,
                    options: DerivativeOptions = DerivativeOptions()) -> Path:
    """
    Write the figure of one quantity ('x', 'y' or 'angle') and return its path.

    The truth's position is drawn from every truth sample (the kinematics does not lose
    frames), the estimate at the matched frames; the velocity and acceleration panels draw the
    evaluation's derivatives of both at the matched frames.
    """
    t, t_all = series.t_s, series.truth_all_t_s
    if quantity in ('x', 'y'):
        axis = 0 if quantity == 'x' else 1
        truth_all = series.truth_all_uv[:, axis]
        est = series.est_uv[:, axis]
        error = est - series.truth_uv[:, axis]
        unit, title = 'px', f'{quantity.upper()} position'
        first_label = f'{title} ({unit})'
    elif quantity == 'angle':
        truth_all = _unwrap_finite(series.truth_all_angle)
        error = series.est_angle - series.truth_angle   # already circular
        est = truth_all[series.matched_in_truth_all] + error
        unit, title = 'deg', 'Rotation'
        first_label = 'Rotation, unwrapped (deg)'
    else:
        raise ValueError(f'unknown quantity {quantity!r}')
    vt, ve = series.velocity[quantity]
    at, ae = series.acceleration[quantity]
    spans = _lost_spans(series, options.gap_factor)
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True,
                             gridspec_kw={'height_ratios': [3, 2, 2, 1.6]})
    panels = ((t_all, truth_all, est, first_label),
              (t, vt, ve, f'velocity ({unit}/s)'),
              (t, at, ae, f'acceleration ({unit}/s$^2$)'))
    for i, (ax, (t_t, y_t, y_e, ylabel)) in enumerate(zip(axes, panels)):
        _shade(ax, spans, label=i == 0)
        ax.plot(*_broken(t, y_e, options.gap_factor), color=ESTIMATE_COLOUR, lw=1.0,
                marker='o', ms=1.8, alpha=0.9, label='estimate (tracker)', zorder=2)
        ax.plot(*_broken(t_t, y_t, options.gap_factor), color=TRUTH_COLOUR, lw=1.8,
                label='truth (kinematics)', zorder=3)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    _shade(axes[3], spans, label=False)
    axes[3].axhline(0.0, color='0.4', lw=0.8)
    axes[3].plot(*_broken(t, error, options.gap_factor), color=ERROR_COLOUR, lw=1.0,
                 marker='o', ms=1.8)
    axes[3].set_ylabel(f'error ({unit})')
    axes[3].set_xlabel('time (s, from the first truth stamp)')
    axes[3].grid(True, alpha=0.3)
    axes[0].legend(loc='best', fontsize=9, framealpha=0.85)
    fig.suptitle(f'{title}: estimate over truth, velocity, acceleration and error',
                 fontsize=13)
    fig.tight_layout()
    out = Path(path)
    with atomic_path(out) as partial:   # a kill mid-way leaves no half PNG
        fig.savefig(partial, dpi=110)
    plt.close(fig)
    return out


def image_plane_figure(series: MatchedSeries, image_size: tuple[int, int], path: str | Path
                       ) -> Path:
    """Write the marker's path in the image (truth and estimate) and return its path."""
    fig, ax = plt.subplots(figsize=(8, 6.4))
    ax.plot(series.truth_all_uv[:, 0], series.truth_all_uv[:, 1], color=TRUTH_COLOUR, lw=2.0,
            label='truth')
    ax.plot(series.est_uv[:, 0], series.est_uv[:, 1], '.', color=ESTIMATE_COLOUR, ms=2.5,
            label='estimate')
    width, height = image_size
    if width and height:
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.add_patch(plt.Rectangle((0, 0), width, height, fill=False, color='0.5', lw=1))
    else:
        ax.invert_yaxis()
    ax.set_aspect('equal')
    ax.set_xlabel('u (px)')
    ax.set_ylabel('v (px)')
    ax.set_title('Marker in the image: truth path and estimates')
    ax.legend(loc='upper right')
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    with atomic_path(out) as partial:   # a kill mid-way leaves no half PNG
        fig.savefig(partial, dpi=110)
    plt.close(fig)
    return out


def write_plots(series: MatchedSeries, out_dir: str | Path, image_size: tuple[int, int],
                options: DerivativeOptions = DerivativeOptions()) -> list[Path]:
    """Write every plot into out_dir and return their paths."""
    out = Path(out_dir)
    paths = [quantity_figure(series, q, out / f'plot_{q}.png', options)
             for q in ('x', 'y', 'angle')]
    paths.append(image_plane_figure(series, image_size, out / 'plot_image_plane.png'))
    return paths
