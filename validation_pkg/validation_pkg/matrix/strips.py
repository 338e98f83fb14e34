"""
Worst-frame strips: the camera frames where a method did worst, truth and estimate drawn.

The frames are read from the live recording's images (the re-tracked bag has none), by
stamp, raw or, in a compressed-only recording, from the image topic + `/compressed`; the
frames are chosen by `scoring.detection.worst_frames`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from bag_pkg.reader import BagReader
from common_pkg.contract import COMPRESSED_SUFFIX, IMAGE_TOPIC
import cv2
import numpy as np
from numpy.typing import NDArray
from tracker_pkg.cdr_messages import header_stamp_ns_from_cdr
from tracker_pkg.compressed_image import frame_from_cdr
from validation_pkg.scoring.detection import FrameDetections, VISIBILITY_NAMES

# Yellow and magenta, outlined in black: readable on any band colour and on the tissue.
TRUTH_RGB = (255, 225, 0)
ESTIMATE_RGB = (240, 40, 240)
TILE_WIDTH_PX = 320
DIRECTION_LENGTH_PX = 40.0          # drawn direction arrows, in tile pixels
CROP_MARGIN_PX = 60.0               # around truth and estimate, in image pixels
CROP_MIN_WIDTH_PX = 200.0


def read_frames(bag: Path, stamps_ns: Sequence[int], topic: str = IMAGE_TOPIC
                ) -> dict[int, NDArray[np.uint8]]:
    """
    Return the RGB images of a recording with these stamps (those found).

    The raw topic, else its compressed one (JPEG or PNG); every frame is decoded by
    `tracker_pkg.compressed_image.frame_from_cdr`, the tracker's own reader.
    """
    wanted = {int(t) for t in stamps_ns}
    found: dict[int, NDArray[np.uint8]] = {}
    with BagReader(bag) as reader:
        if topic not in reader.topics:
            topic += COMPRESSED_SUFFIX
            if topic not in reader.topics:
                return found
        msg_type = reader.topics[topic].msg_type
        for msg in reader.messages(topics=[topic]):
            t_ns = header_stamp_ns_from_cdr(msg.data)  # decode only the frames wanted
            if t_ns in wanted and t_ns not in found:
                found[t_ns] = np.array(frame_from_cdr(msg_type, msg.data).rgb)
                if len(found) == len(wanted):
                    break
    return found


def _direction(angle_deg: float) -> tuple[float, float]:
    # The project's in-image angle: atan2(-dx, dy), from image +y toward -x.
    a = math.radians(angle_deg)
    return -math.sin(a), math.cos(a)


def _draw_pose(img: NDArray[np.uint8], uv: NDArray[np.float64], angle_deg: float,
               rgb: tuple[int, int, int], marker: int) -> None:
    if not np.all(np.isfinite(uv)):
        return
    centre = (int(round(uv[0])), int(round(uv[1])))
    for colour, width in (((0, 0, 0), 4), (rgb, 2)):
        cv2.drawMarker(img, centre, colour, marker, 18, width)
        if math.isfinite(angle_deg):
            dx, dy = _direction(angle_deg)
            tip = (int(round(uv[0] + dx * DIRECTION_LENGTH_PX)),
                   int(round(uv[1] + dy * DIRECTION_LENGTH_PX)))
            cv2.arrowedLine(img, centre, tip, colour, width, tipLength=0.25)


def crop_box(points: Sequence[NDArray[np.float64]], image_size: tuple[int, int]
             ) -> tuple[int, int, int, int]:
    """
    Return (x0, y0, width, height) of a 4:3 crop holding the points with a margin.

    At least CROP_MIN_WIDTH_PX wide, so that the band is large in the tile; the whole frame
    when there is no point or the points are far apart.
    """
    width, height = image_size
    finite = [p for p in points if np.all(np.isfinite(p))]
    if not finite:
        return 0, 0, width, height
    pts = np.asarray(finite, dtype=np.float64)
    lo, hi = pts.min(axis=0) - CROP_MARGIN_PX, pts.max(axis=0) + CROP_MARGIN_PX
    w = max(CROP_MIN_WIDTH_PX, hi[0] - lo[0], (hi[1] - lo[1]) * 4.0 / 3.0)
    w = min(w, width)
    h = min(w * 3.0 / 4.0, height)
    cx, cy = (lo + hi) / 2.0
    x0 = int(round(min(max(cx - w / 2.0, 0.0), width - w)))
    y0 = int(round(min(max(cy - h / 2.0, 0.0), height - h)))
    return x0, y0, int(round(w)), int(round(h))


def annotate(img: NDArray[np.uint8], d: FrameDetections, i: int) -> NDArray[np.uint8]:
    """Return frame i cropped around truth and estimate, both drawn, with a label."""
    x0, y0, w, h = crop_box([d.truth_uv[i], d.est_uv[i]], (img.shape[1], img.shape[0]))
    scale = TILE_WIDTH_PX / w
    out = cv2.resize(np.ascontiguousarray(img[y0:y0 + h, x0:x0 + w]),
                     (TILE_WIDTH_PX, int(round(h * scale))), interpolation=cv2.INTER_LINEAR)
    offset = np.array([x0, y0], dtype=np.float64)
    _draw_pose(out, (d.truth_uv[i] - offset) * scale, d.truth_angle_deg[i], TRUTH_RGB,
               cv2.MARKER_CROSS)
    _draw_pose(out, (d.est_uv[i] - offset) * scale, d.est_angle_deg[i], ESTIMATE_RGB,
               cv2.MARKER_TILTED_CROSS)
    vis = VISIBILITY_NAMES[int(d.visibility[i])]
    if math.isfinite(d.visible_fraction[i]):
        vis += f' {d.visible_fraction[i]:.0%}'
    if d.present[i]:
        err = f'{d.error_px[i]:.1f} px'
        if math.isfinite(d.angle_error_deg[i]):
            err += f', {d.angle_error_deg[i]:.0f} deg'
    else:
        err = 'no estimate'
    for row, text in enumerate((f'frame {i}: {vis}', err)):
        y = 16 + 16 * row
        cv2.putText(out, text, (5, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3,
                    cv2.LINE_AA)
        cv2.putText(out, text, (5, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return out


def write_strip(path: Path, bag: Path, d: FrameDetections, frames: Sequence[int]) -> Path | None:
    """
    Write a strip of the given frames (left to right); None when no image was found.

    :param bag: the recording that holds the camera images.
    """
    images = read_frames(bag, [int(d.t_ns[i]) for i in frames])
    tiles = [annotate(images[int(d.t_ns[i])], d, i) for i in frames
             if int(d.t_ns[i]) in images]
    if not tiles:
        return None
    height = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, height - t.shape[0]), (0, 2), (0, 0)), constant_values=255)
             for t in tiles]
    strip = np.concatenate(tiles, axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR)):
        raise OSError(f'cannot write {path}')
    return path
