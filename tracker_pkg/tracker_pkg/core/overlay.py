"""
The tracker's overlay: V-RBR, the crossbar (VDMC), the static graph (VSG) and a status line.

- V-RBR: the virtual rotating bounding rectangle, outlined in the VM colour.
- VDMC (virtual dynamic multi-line crossbar): a vertical and a horizontal line through the
  centroid, across the whole frame, plus the fit line (V-FL) along the shaft with an arrow
  toward the tool tip.
- VSG (virtual static graph): fixed axes with ticks and labels in the lower-left corner,
  showing the image axes (x right, y down) the position is measured in.
- Status: found/lost, centroid, signed and paper angles, time per frame.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.core.estimator import Estimate
from tracker_pkg.core.tracker import TrackResult

_SHIFT = 4


@dataclass(frozen=True)
class OverlayStyle:
    """Colours (RGB) and sizes of the overlay."""

    vrbr_rgb: tuple[int, int, int] = (0, 0, 255)
    crossbar_rgb: tuple[int, int, int] = (255, 255, 0)
    fit_line_rgb: tuple[int, int, int] = (255, 0, 255)
    graph_rgb: tuple[int, int, int] = (255, 255, 255)
    text_rgb: tuple[int, int, int] = (255, 255, 255)
    lost_rgb: tuple[int, int, int] = (255, 64, 64)
    graph_size_px: int = 90
    fit_line_half_length_px: float = 80.0


def _pt(xy: NDArray | tuple[float, float]) -> tuple[int, int]:
    return (int(round(float(xy[0]) * (1 << _SHIFT))), int(round(float(xy[1]) * (1 << _SHIFT))))


def draw_static_graph(image: NDArray[np.uint8], style: OverlayStyle) -> None:
    """Draw the VSG: fixed x and y axes with ticks and labels, lower-left corner, in place."""
    h = image.shape[0]
    size = style.graph_size_px
    ox, oy = 12, h - 12 - size
    c = style.graph_rgb
    cv2.arrowedLine(image, (ox, oy), (ox + size, oy), c, 1, cv2.LINE_AA, tipLength=0.08)
    cv2.arrowedLine(image, (ox, oy), (ox, oy + size), c, 1, cv2.LINE_AA, tipLength=0.08)
    for k in range(1, 4):
        t = k * size // 4
        cv2.line(image, (ox + t, oy - 3), (ox + t, oy + 3), c, 1, cv2.LINE_AA)
        cv2.line(image, (ox - 3, oy + t), (ox + 3, oy + t), c, 1, cv2.LINE_AA)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(image, 'x', (ox + size + 4, oy + 4), font, 0.4, c, 1, cv2.LINE_AA)
    cv2.putText(image, 'y', (ox - 4, oy + size + 12), font, 0.4, c, 1, cv2.LINE_AA)
    cv2.putText(image, '0', (ox - 10, oy - 4), font, 0.35, c, 1, cv2.LINE_AA)


def status_text(result: TrackResult) -> str:
    """Return the one-line status drawn on the overlay."""
    if not result.found:
        return f'LOST ({result.reason})' if result.reason else 'LOST'
    u, v = result.centroid_px
    return (f'({u:.1f}, {v:.1f}) px  angle {result.angle_deg:+.1f} deg  '
            f'paper {result.paper_angle_deg:.1f} deg  {result.timings.total_ms:.2f} ms')


def draw_overlay(rgb: NDArray[np.uint8], result: TrackResult,
                 style: OverlayStyle | None = None) -> NDArray[np.uint8]:
    """
    Return a copy of the frame with the V-RBR, the VDMC, the VSG and the status drawn.

    :param rgb: the tracked frame (H, W, 3), RGB; not modified.
    """
    st = style or OverlayStyle()
    out = rgb.copy()
    draw_static_graph(out, st)
    _draw_result(out, result, st)
    colour = st.text_rgb if result.found else st.lost_rgb
    text = status_text(result)
    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), base = cv2.getTextSize(text, font, 0.45, 1)
    # A dark box behind the text keeps it readable on any background.
    cv2.rectangle(out, (4, 4), (12 + tw, 10 + th + base), (0, 0, 0), -1)
    cv2.putText(out, text, (8, 8 + th), font, 0.45, colour, 1, cv2.LINE_AA)
    return out


def _draw_result(out: NDArray[np.uint8], result: TrackResult, st: OverlayStyle,
                 crossbar: bool = True) -> None:
    """Draw a found result's crossbar (optional), V-RBR, fit line and centre, in place."""
    h, w = out.shape[:2]
    if result.found and result.centroid_px is not None:
        u, v = result.centroid_px
        if crossbar:
            cv2.line(out, _pt((u, 0)), _pt((u, h - 1)), st.crossbar_rgb, 1, cv2.LINE_AA,
                     _SHIFT)
            cv2.line(out, _pt((0, v)), _pt((w - 1, v)), st.crossbar_rgb, 1, cv2.LINE_AA,
                     _SHIFT)
        if result.corners_px is not None:
            pts = np.round(np.asarray(result.corners_px) * (1 << _SHIFT)).astype(np.int32)
            cv2.polylines(out, [pts.reshape(-1, 1, 2)], True, st.vrbr_rgb, 2, cv2.LINE_AA,
                          _SHIFT)
        if result.direction is not None:
            dx, dy = result.direction
            r = st.fit_line_half_length_px
            cv2.line(out, _pt((u - r * dx, v - r * dy)), _pt((u + r * dx, v + r * dy)),
                     st.fit_line_rgb, 1, cv2.LINE_AA, _SHIFT)
            tip = (int(round(u + r * dx)), int(round(v + r * dy)))
            mid = (int(round(u + 0.6 * r * dx)), int(round(v + 0.6 * r * dy)))
            cv2.arrowedLine(out, mid, tip, st.fit_line_rgb, 2, cv2.LINE_AA, tipLength=0.4)
        cv2.circle(out, _pt((u, v)), 3 << _SHIFT, st.crossbar_rgb, -1, cv2.LINE_AA, _SHIFT)


# Label colours of the instruments, in their order (RGB): distinct from the drawing colours.
INSTRUMENT_LABEL_RGB = ((80, 255, 80), (80, 200, 255), (255, 160, 40))


def draw_instruments_overlay(rgb: NDArray[np.uint8], answers: Sequence[tuple[str, Estimate]],
                             style: OverlayStyle | None = None) -> NDArray[np.uint8]:
    """
    Return a copy of the frame with every instrument drawn and named, and a status line each.

    A found band gets its V-RBR, fit line and centre as in draw_overlay, with its name beside
    it; a predicted one a ring at the prediction; a lost one only its status line.
    """
    st = style or OverlayStyle()
    out = rgb.copy()
    draw_static_graph(out, st)
    font = cv2.FONT_HERSHEY_SIMPLEX
    lines = []
    for k, (name, e) in enumerate(answers):
        label_rgb = INSTRUMENT_LABEL_RGB[k % len(INSTRUMENT_LABEL_RGB)]
        result = e.raw
        if e.pose_uv_angle is not None and e.status == 'tracked' and result.found:
            _draw_result(out, result, st, crossbar=False)
        if e.pose_uv_angle is not None:
            u, v = e.pose_uv_angle[0], e.pose_uv_angle[1]
            cv2.circle(out, _pt((u, v)), 9 << _SHIFT, label_rgb, 1, cv2.LINE_AA, _SHIFT)
            cv2.putText(out, name, (int(round(u)) + 12, int(round(v)) - 12), font, 0.5,
                        label_rgb, 1, cv2.LINE_AA)
            lines.append((f'{name}: {e.status} ({u:.1f}, {v:.1f}) px  '
                          f'angle {e.pose_uv_angle[2]:+.1f} deg', label_rgb))
        else:
            why = f' ({e.refused_reason})' if e.refused_reason else ''
            lines.append((f'{name}: LOST{why}', st.lost_rgb))
    y = 4
    for text, colour in lines:
        (tw, th), base = cv2.getTextSize(text, font, 0.45, 1)
        cv2.rectangle(out, (4, y), (12 + tw, y + 6 + th + base), (0, 0, 0), -1)
        cv2.putText(out, text, (8, y + 4 + th), font, 0.45, colour, 1, cv2.LINE_AA)
        y += 8 + th + base
    return out
