"""
The Fast DDS profile of a run, sized for the scenario's camera images; no rclpy here.

A sample larger than the shared-memory segment falls back to fragmented UDP, where camera
images are mostly lost without a counter moving (measured with the shipped 8 MiB segment: 17
of 20 images of 2048x1536 arrived, none of 4096x3072). So run_pipeline writes a profile of its
own into the run's folder when the shipped one is too small: the same transports, with a
segment of `IMAGES_IN_FLIGHT` images (the simulator's image and the tracker's overlay each go
through their own participant's segment). The pages of a segment are used only as samples are
written, but a segment larger than the free space of /dev/shm cannot hold them: refused.
"""
from __future__ import annotations

import os
from pathlib import Path
import re

from validation_pkg.errors import PipelineError

SHIPPED_SEGMENT_BYTES = 8 * 2**20
IMAGES_IN_FLIGHT = 4
# Room for the sample headers and the small topics next to the images in one segment.
SEGMENT_SLACK_BYTES = 2**20
RGB8_BYTES_PER_PIXEL = 3
SHM_DIR = Path('/dev/shm')
_SEGMENT_RE = re.compile(r'<segment_size>\s*(\d+)\s*</segment_size>')


def image_bytes(width_px: int, height_px: int) -> int:
    """Return the payload of one rgb8 camera image."""
    return int(width_px) * int(height_px) * RGB8_BYTES_PER_PIXEL


def segment_bytes_for(width_px: int, height_px: int) -> int:
    """Return the shared-memory segment a run at this resolution needs (whole MiB)."""
    need = IMAGES_IN_FLIGHT * image_bytes(width_px, height_px) + SEGMENT_SLACK_BYTES
    mib = -(-max(need, SHIPPED_SEGMENT_BYTES) // 2**20)
    return mib * 2**20


def segment_size_of(profile_text: str) -> int | None:
    """Return the shared-memory segment size a profile sets, None when it sets none."""
    found = _SEGMENT_RE.search(profile_text)
    return int(found.group(1)) if found else None


def shm_free_bytes(shm_dir: Path = SHM_DIR) -> int | None:
    """Return the free bytes of the shared-memory file system, None when unknown."""
    try:
        st = os.statvfs(shm_dir)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def run_profile(shipped: Path, out_dir: Path, width_px: int, height_px: int,
                shm_free: int | None = None) -> Path:
    """
    Return the profile for a run: the shipped one, or a copy with a larger segment.

    The copy is written to out_dir when the shipped segment cannot hold the images.

    :raises PipelineError: the images need more shared memory than /dev/shm has free.
    """
    text = shipped.read_text()
    have = segment_size_of(text) or 0
    need = segment_bytes_for(width_px, height_px)
    if need <= have:
        return shipped
    free = shm_free if shm_free is not None else shm_free_bytes()
    if free is not None and 2 * need > free:
        raise PipelineError(
            f'images of {width_px}x{height_px} need shared-memory segments of '
            f'{need / 2**20:.0f} MiB for the simulator and the tracker, but /dev/shm has '
            f'{free / 2**20:.0f} MiB free (a larger /dev/shm, or a smaller camera)')
    path = out_dir / 'fastdds_profile.xml'
    sized = _SEGMENT_RE.sub(f'<segment_size>{need}</segment_size>', text, count=1)
    path.write_text(sized.replace(
        '<profiles ', f'<!-- segment sized by run_pipeline for {width_px}x{height_px} '
        'images -->\n<profiles ', 1))
    return path
