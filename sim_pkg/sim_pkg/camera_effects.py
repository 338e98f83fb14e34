"""
The endoscope camera's image formation after the ideal render: optics, sensor, encoding.

No ROS and no MuJoCo here: numpy and OpenCV on images. The MuJoCo render is the ideal
pinhole image, treated as sRGB-encoded; every effect works in linear light on float32
images and the result is encoded once with the camera's gamma. The order is the light's
path: defocus (pillbox), lens distortion (plumb_bob remap), vignetting (cos^4), exposure,
sensor noise and full-well clipping, gain and white balance with clipping at full scale,
gamma encoding to 8 bits, JPEG round trip. Motion blur (sub-frames averaged in linear light)
and dropped frames are driven by the simulator with the helpers below.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
import math

import cv2
import numpy as np
from numpy.typing import NDArray

# Above this many electrons a pixel's shot noise is drawn as a Gaussian of the Poisson mean
# and variance (skewness 1/sqrt(lambda) < 0.1): numpy's Poisson sampler costs 76 ms per
# 640x480 frame, the Gaussian 13 ms; below it the draw is exactly Poisson.
POISSON_EXACT_BELOW_E = 100.0
NOISE_STREAM = 1  # seed streams: (scenario seed, frame index, stream)
DROP_STREAM = 2
RIGHT_NOISE_STREAM = 3  # a stereo pair's right eye: noise independent of the left eye's
DISTORTION_TOLERANCE_PX = 1e-3  # the inverted lens model must reproduce each pixel this well
MARGIN_EXTRA_PX = 2  # beyond the farthest source pixel: bilinear support and rounding
ENCODE_LUT_SIZE = 1 << 16
# Motion blur renders one sub-frame per this much exposure: at the fastest suture motion
# (180 px/s) sub-frames 2 ms apart are 0.4 px apart, a continuous streak, at half the renders
# of one per 1 ms physics step (6.5 ms each at 640x480).
SUBFRAME_SPACING_S = 0.002


@dataclass(frozen=True)
class CameraEffects:
    """Camera effects of a scenario's camera section; every default is 'off'."""

    exposure_time_s: float = 0.0  # motion-blur integration window ending at the frame time
    exposure: float = 1.0  # light collected relative to the render's (before the sensor)
    gain: float = 1.0  # sensor gain (after the noise: amplifies it)
    full_well_e: float = 0.0  # electrons at full scale; 0: no sensor noise
    read_noise_e: float = 0.0  # Gaussian read noise sigma in electrons
    gamma: float | None = None  # encoding gamma; None: the sRGB curve (the render's own)
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # per-channel gains, R G B
    vignetting: float = 0.0  # weight of the cos^4 falloff, 0..1
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    defocus_radius_px: float = 0.0  # pillbox (circle of confusion) radius
    jpeg_quality: int = 0  # 1..100; 0: no JPEG round trip
    drop_probability: float = 0.0  # per frame, seeded

    @property
    def image_effects_on(self) -> bool:
        """Return whether the published image differs from the plain render."""
        return (self.exposure_time_s > 0.0 or self.exposure != 1.0 or self.gain != 1.0
                or self.full_well_e > 0.0 or self.gamma is not None
                or self.white_balance != (1.0, 1.0, 1.0) or self.vignetting > 0.0
                or self.distortion_on or self.defocus_radius_px > 0.0
                or self.jpeg_quality > 0)

    @property
    def distortion_on(self) -> bool:
        """Return whether any plumb_bob coefficient is non-zero."""
        return any(c != 0.0 for c in self.distortion)


# --- colour encoding ---------------------------------------------------------------------
def srgb_to_linear(encoded: NDArray) -> NDArray[np.float32]:
    """Return linear intensities of sRGB-encoded values in [0, 1] (IEC 61966-2-1)."""
    v = np.asarray(encoded, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(linear: NDArray) -> NDArray[np.float64]:
    """Return sRGB-encoded values in [0, 1] of linear intensities in [0, 1]."""
    v = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1.0 / 2.4) - 0.055)


def linear_to_gamma(linear: NDArray, gamma: float) -> NDArray[np.float64]:
    """Return values encoded with a pure power law, V = L^(1 / gamma)."""
    return np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0) ** (1.0 / gamma)


DECODE_LUT = srgb_to_linear(np.arange(256) / 255.0)
_DECODE_TABLE = DECODE_LUT.reshape(1, 256)


def decode_rgb8(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Return the linear float32 image of an sRGB-encoded rgb8 image (a new array)."""
    return cv2.LUT(np.ascontiguousarray(rgb), _DECODE_TABLE)  # 1.2 ms, numpy's take 3 ms


def encode_lut(gamma: float | None) -> NDArray[np.uint8]:
    """
    Return the 8-bit encoding table over ENCODE_LUT_SIZE linear levels (bin centres).

    Level i stands for linear [i, i + 1) / (size - 1), the last for 1.0 exactly. The table
    encodes a 640x480 frame in 2 ms (the sRGB formula: 27 ms, a power law: 15 ms); each 8-bit
    sRGB value decodes into a bin that encodes back to it (the round trip is exact).
    """
    levels = np.minimum((np.arange(ENCODE_LUT_SIZE) + 0.5) / (ENCODE_LUT_SIZE - 1), 1.0)
    levels[0] = 0.0
    encoded = linear_to_srgb(levels) if gamma is None else linear_to_gamma(levels, gamma)
    return np.round(encoded * 255.0).astype(np.uint8)


def encode_rgb8(linear: NDArray[np.float32], lut: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Return the rgb8 image of a linear image in [0, 1] through an encode_lut table."""
    scaled = np.clip(linear, 0.0, 1.0)
    scaled *= np.float32(ENCODE_LUT_SIZE - 1)
    return np.take(lut, scaled.astype(np.uint16))


# --- optics --------------------------------------------------------------------------------
def pillbox_kernel(radius_px: float, supersample: int = 8) -> NDArray[np.float32]:
    """Return a normalised disc kernel: each tap is the pixel's area inside the disc."""
    half = int(math.ceil(radius_px - 0.5)) if radius_px > 0.5 else 0
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    taps = np.arange(-half, half + 1, dtype=np.float64)
    sub = (taps[:, None] + offsets[None, :]).reshape(-1)
    inside = (sub[:, None] ** 2 + sub[None, :] ** 2) <= radius_px ** 2
    n = 2 * half + 1
    kernel = inside.reshape(n, supersample, n, supersample).mean(axis=(1, 3))
    if kernel.sum() == 0.0:  # a radius below half a sub-sample: no blur
        kernel[half, half] = 1.0
    return (kernel / kernel.sum()).astype(np.float32)


def distort_normalized(xy: NDArray[np.float64],
                       d: tuple[float, float, float, float, float]) -> NDArray[np.float64]:
    """Return OpenCV's plumb_bob distortion of normalised points (N, 2)."""
    k1, k2, p1, p2, k3 = d
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def undistort_normalized(xy_d: NDArray[np.float64],
                         d: tuple[float, float, float, float, float],
                         iterations: int = 30) -> NDArray[np.float64]:
    """Return the ideal normalised points whose plumb_bob distortion is xy_d (Newton)."""
    k1, k2, p1, p2, k3 = d
    xy = xy_d.copy()
    for _ in range(iterations):
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
        residual = distort_normalized(xy, d) - xy_d
        a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        c = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        e = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * e - b * c
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        step_x = (e * residual[:, 0] - b * residual[:, 1]) / det
        step_y = (a * residual[:, 1] - c * residual[:, 0]) / det
        xy[:, 0] -= step_x
        xy[:, 1] -= step_y
        if max(np.abs(step_x).max(), np.abs(step_y).max()) < 1e-13:
            break
    return xy


def distortion_source_map(k: NDArray[np.float64], d: tuple[float, float, float, float, float],
                          width: int, height: int) -> NDArray[np.float64]:
    """
    Return, for every pixel of the distorted image, where it is in the ideal image (H, W, 2).

    The published pixel (u, v) sees the ideal ray whose plumb_bob projection with K and D is
    (u, v); the map is in the ideal image's pixel coordinates and may leave it (barrel
    corners). Raises ValueError where the lens model cannot be inverted.
    """
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    xy_d = np.stack([(u.ravel() - cx) / fx, (v.ravel() - cy) / fy], axis=1)
    xy = undistort_normalized(xy_d, d)
    back = distort_normalized(xy, d)
    error_px = np.abs(back - xy_d).max() * max(fx, fy)
    if not error_px <= DISTORTION_TOLERANCE_PX:
        raise ValueError(f'the lens model cannot be inverted over the image (residual '
                         f'{error_px:.3g} px): the distortion is too strong')
    src = np.stack([xy[:, 0] * fx + cx, xy[:, 1] * fy + cy], axis=1)
    return src.reshape(height, width, 2)


def vignetting_map(k: NDArray[np.float64], width: int, height: int,
                   weight: float) -> NDArray[np.float32]:
    """Return the relative illumination (1 - w) + w cos^4(theta), theta the ray's angle."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    tan2 = ((u - k[0, 2]) / k[0, 0]) ** 2 + ((v - k[1, 2]) / k[1, 1]) ** 2
    cos4 = 1.0 / (1.0 + tan2) ** 2
    return ((1.0 - weight) + weight * cos4).astype(np.float32)


# --- sensor --------------------------------------------------------------------------------
def frame_rng(seed: int, frame_index: int, stream: int) -> np.random.Generator:
    """Return the generator of one frame and purpose (same seed and index, same draws)."""
    return np.random.default_rng([seed, frame_index, stream])


def sensor_signal(linear: NDArray[np.float32], full_well_e: float, read_noise_e: float,
                  rng: np.random.Generator | None) -> NDArray[np.float32]:
    """
    Return the sensor's signal (fraction of full well, clipped to [0, 1]).

    The signal in electrons is linear * full_well_e; shot noise is Poisson in electrons and
    read noise Gaussian (sigma read_noise_e); the well saturates at full_well_e. Without a
    full well (0) the signal is the clipped light itself.
    """
    if full_well_e <= 0.0 or rng is None:
        return np.clip(linear, 0.0, 1.0).astype(np.float32)
    electrons = np.maximum(linear, 0.0).astype(np.float32) * np.float32(full_well_e)
    # one Gaussian draw of variance shot + read for the bright pixels (float32: 2x faster)
    sigma_e = np.sqrt(electrons + np.float32(read_noise_e ** 2))
    noisy = electrons + sigma_e * rng.standard_normal(electrons.shape, dtype=np.float32)
    low = electrons < POISSON_EXACT_BELOW_E
    if low.any():
        dim = electrons[low].astype(np.float64)
        noisy[low] = rng.poisson(dim) + read_noise_e * rng.standard_normal(dim.shape)
    return np.clip(noisy / np.float32(full_well_e), 0.0, 1.0)


def jpeg_round_trip(rgb: NDArray[np.uint8], quality: int) -> NDArray[np.uint8]:
    """Return the rgb8 image after JPEG encoding at quality 1..100 and decoding."""
    ok, data = cv2.imencode('.jpg', np.ascontiguousarray(rgb[..., ::-1]),
                            [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError('JPEG encoding failed')
    return np.ascontiguousarray(cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1])


# --- motion blur and drops -----------------------------------------------------------------
def subframe_steps(exposure_time_s: float, timestep_s: float, n_substeps: int,
                   spacing_s: float = SUBFRAME_SPACING_S) -> list[int]:
    """
    Return the physics steps (0-based, of one frame's n_substeps) to render for motion blur.

    Sub-frames are s = round(spacing_s / timestep_s) physics steps apart (at least 1), and
    N = round(exposure_time_s / (s timestep_s)) of them (at least 1) end at the frame's last
    step, the frame instant itself; each stands for s timesteps of the exposure, so together
    they cover the exposure to within half a spacing. N s never exceeds one frame.
    """
    stride = max(1, round(spacing_s / timestep_s))
    n = max(1, round(exposure_time_s / (stride * timestep_s)))
    n = min(n, (n_substeps - 1) // stride + 1)
    return [n_substeps - 1 - stride * i for i in reversed(range(n))]


def frame_dropped(seed: int, frame_index: int, probability: float) -> bool:
    """Return whether the camera drops this frame (seeded per frame index)."""
    if probability <= 0.0:
        return False
    return bool(frame_rng(seed, frame_index, DROP_STREAM).random() < probability)


class CameraPipeline:
    """The post-processing of one camera: built once, applied to each frame's ideal render."""

    def __init__(self, effects: CameraEffects, k: NDArray[np.float64], width: int,
                 height: int, seed: int) -> None:
        """
        Precompute the maps of a camera with intrinsics K and the output size.

        Raises ValueError when the distortion cannot be inverted over the image.
        """
        self.effects = effects
        self.width, self.height = width, height
        self.seed = seed
        self.noise_stream = NOISE_STREAM
        self.margin_px = (0, 0)  # (x, y) the ideal render extends beyond the output
        self._maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None
        if effects.distortion_on:
            src = distortion_source_map(k, effects.distortion, width, height)
            over_x = max(-src[..., 0].min(), src[..., 0].max() - (width - 1), 0.0)
            over_y = max(-src[..., 1].min(), src[..., 1].max() - (height - 1), 0.0)
            mx = int(math.ceil(over_x)) + MARGIN_EXTRA_PX if over_x > 0.0 else 0
            my = int(math.ceil(over_y)) + MARGIN_EXTRA_PX if over_y > 0.0 else 0
            if mx > width or my > height:
                raise ValueError(f'the distortion needs an ideal render more than 3 times the '
                                 f'image ({width + 2 * mx}x{height + 2 * my})')
            self.margin_px = (mx, my)
            self._maps = ((src[..., 0] + mx).astype(np.float32),
                          (src[..., 1] + my).astype(np.float32))
        self._kernel = (pillbox_kernel(effects.defocus_radius_px)
                        if effects.defocus_radius_px > 0.0 else None)
        self._vignetting = (vignetting_map(k, width, height, effects.vignetting)[..., None]
                            if effects.vignetting > 0.0 else None)
        self._channel_gain = (np.float32(effects.gain)
                              * np.asarray(effects.white_balance, dtype=np.float32))
        self._lut = encode_lut(effects.gamma)

    def with_noise_stream(self, stream: int) -> 'CameraPipeline':
        """Return the same camera (maps shared, read only) drawing its noise from a stream."""
        other = copy.copy(self)
        other.noise_stream = stream
        return other

    @property
    def render_size(self) -> tuple[int, int]:
        """Return (width, height) of the ideal render the pipeline needs."""
        return self.width + 2 * self.margin_px[0], self.height + 2 * self.margin_px[1]

    def process(self, linear: NDArray[np.float32], frame_index: int) -> NDArray[np.uint8]:
        """Return the published rgb8 image of a linear ideal render (render_size)."""
        e = self.effects
        img = linear
        if self._kernel is not None:
            img = cv2.filter2D(img, -1, self._kernel, borderType=cv2.BORDER_REFLECT)
        if self._maps is not None:
            img = cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
        if self._vignetting is not None:
            img = img * self._vignetting
        if e.exposure != 1.0:
            img = img * np.float32(e.exposure)
        rng = (frame_rng(self.seed, frame_index, self.noise_stream) if e.full_well_e > 0.0
               else None)
        signal = sensor_signal(img, e.full_well_e, e.read_noise_e, rng)
        signal *= self._channel_gain
        rgb = encode_rgb8(signal, self._lut)
        if e.jpeg_quality > 0:
            rgb = jpeg_round_trip(rgb, e.jpeg_quality)
        return rgb
