"""
A geometric model of the coloured band for the fast method: axis from the shaft, true centre.

The band is a short cylinder around the shaft. Two effects make its plain pixel centroid and
its own principal axis poor estimates of the marker (the band's centre on the shaft axis) and
of the shaft's direction:

- A band about as long as it is wide has no reliable long axis of its own (seen along the
  shaft it is even wider than long). The grey shaft next to it is long: the least-squares line
  through the band's pixels and the shaft's pixels within a few band widths is the shaft axis.
- The end cap facing the camera (cap A) is hidden by the shaft that leaves it toward the
  camera, so the visible colour is shifted toward the other end (cap B), by up to half the
  band's width when the shaft points at the camera. band_geometry models the band as the
  cylinder it is (caps as ellipses, perspective through the caps' apparent radii) and returns
  the image of its centre.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class BandGeometry:
    """
    The band measured along and across the axis (pixels).

    center_px: image of the band's centre; width_px: largest width across the axis;
    length_px: visible length along it; cap_ellipse_px: half minor axis of cap A's ellipse;
    extent_px: (start, end) of the colour along the axis from center_px; radius_px: the
    apparent radius at the centre (depth = f * band radius / radius_px).
    """

    center_px: tuple[float, float]
    width_px: float
    length_px: float
    cap_ellipse_px: float
    extent_px: tuple[float, float]
    radius_px: float
    # The cylinder model's end caps (None without it): image centres and apparent radii of
    # the hidden cap A and the visible cap B, for the 3D estimate (core/mono_3d.py).
    caps_px: tuple[tuple[float, float], tuple[float, float]] | None = None
    cap_radii_px: tuple[float, float] | None = None


def principal_direction(points_px: NDArray[np.float64]) -> tuple[float, float]:
    """Return the unit major axis of a point set (N, 2) by its covariance (sign arbitrary)."""
    d = points_px - points_px.mean(axis=0)
    sxx = float(d[:, 0] @ d[:, 0])
    syy = float(d[:, 1] @ d[:, 1])
    sxy = float(d[:, 0] @ d[:, 1])
    theta = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    return (math.cos(theta), math.sin(theta))


def shaft_assisted_axis(band_px: NDArray[np.float64], shaft_px: NDArray[np.float64],
                        center_px: tuple[float, float], radius_px: float,
                        min_shaft_fraction: float = 0.5) -> tuple[float, float] | None:
    """
    Return the axis through the band and the shaft pixels within radius_px of center_px.

    :param band_px: band pixel coordinates (N, 2), x then y.
    :param shaft_px: shaft-coloured pixel coordinates (M, 2).
    :param min_shaft_fraction: the shaft pixels in the disc must be at least this fraction of
        the band's, or None is returned (the shaft is not seen: use the band alone).
    """
    if len(shaft_px) == 0:
        return None
    d = shaft_px - np.asarray(center_px)
    near = shaft_px[(d * d).sum(axis=1) <= radius_px * radius_px]
    if len(near) < min_shaft_fraction * len(band_px) or len(near) < 10:
        return None
    return principal_direction(np.concatenate([band_px, near]))


def _ray(k_inv: list[list[float]], u: float, v: float) -> tuple[float, float, float]:
    """Return K^-1 (u, v, 1) with plain floats."""
    return (k_inv[0][0] * u + k_inv[0][1] * v + k_inv[0][2],
            k_inv[1][0] * u + k_inv[1][1] * v + k_inv[1][2],
            k_inv[2][0] * u + k_inv[2][1] * v + k_inv[2][2])


def band_geometry(band_px: NDArray[np.float64], axis: tuple[float, float],
                  length_over_radius: float = 0.02 / 0.0042, radius_ratio: float = 0.952,
                  correct_caps: bool = True, strip_px: float = 1.5,
                  iterations: int = 3, k_inv: NDArray[np.float64] | None = None
                  ) -> BandGeometry:
    """
    Measure the band along a known axis and return the image of its centre on the shaft axis.

    On the centre line the colour runs from t1 = s_A + ratio e_A (cap A, hidden by the shaft) to
    t2 = s_B + e_B (cap B's rim). The caps' projected radii r_A, r_B come from the band's width
    along the axis (a line fitted to the width per slice: perspective makes the nearer end
    wider). Each cap's ellipse is e = r cos(tilt), tilt the angle of the shaft to the line of
    sight: with the camera matrix, the caps are rebuilt in 3D along their rays at depths
    proportional to 1 / r and each cap gets the angle of the axis to its own ray (perspective);
    without it, one tilt from the visible length, sin(tilt) = (s_B - s_A) /
    (length_over_radius sqrt(r_A r_B)). A few fixed-point iterations settle s_A, s_B. The
    centre is the image of the 3D midpoint of the caps: their images weighted by depth, i.e.
    by 1 / r.

    :param band_px: band pixel coordinates (N, 2).
    :param axis: unit direction of the shaft axis in the image.
    :param length_over_radius: the band's length over its radius (3D, the model's numbers).
    :param radius_ratio: shaft radius / band radius (how much of cap A the shaft hides).
    :param correct_caps: False returns the plain centroid (no cap model).
    :param strip_px: half width of the centre-line strip that gives t1 and t2.
    :param iterations: fixed-point iterations of the cap model.
    :param k_inv: inverse camera matrix; with it each cap's ellipse comes from the angle of
        the axis to that cap's own line of sight (perspective), not from one common tilt.
    """
    ux, uy = axis
    mean = band_px.mean(axis=0)
    rel = band_px - mean
    s = rel[:, 0] * ux + rel[:, 1] * uy
    n = -rel[:, 0] * uy + rel[:, 1] * ux
    # Across, the visible band stays symmetric about the axis: its mean is on the axis.
    n_min, n_max = float(n.min()), float(n.max())
    width = n_max - n_min + 1.0
    s_lo, s_hi = float(s.min()) - 0.5, float(s.max()) + 0.5
    center_s = 0.0
    e_a = 0.0
    r = 0.5 * width
    radius_px = r
    caps_px = None
    cap_radii_px = None
    strip = np.abs(n - 0.5 * (n_min + n_max)) <= strip_px
    if correct_caps and r >= 3.0 and strip.sum() >= 2:
        t1 = float(s[strip].min()) - 0.5
        t2 = float(s[strip].max()) + 0.5
        # Work with cap A at the low end: mirror s when it is at the high end.
        sign = 1.0 if (t1 - s_lo) >= (s_hi - t2) else -1.0
        if sign < 0.0:
            s = -s
            t1, t2 = -t2, -t1
        # Half width per 2-px slice, then a line through the middle slices.
        k = np.floor((s - t1) / 2.0).astype(np.intp)
        keep = (k >= 0)
        r_of = None
        if keep.sum() > 0:
            k, nn = k[keep], n[keep]
            nb = int(k.max()) + 1
            lo = np.full(nb, np.inf)
            hi = np.full(nb, -np.inf)
            np.minimum.at(lo, k, nn)
            np.maximum.at(hi, k, nn)
            centres = t1 + 2.0 * np.arange(nb) + 1.0
            half = 0.5 * (hi - lo + 1.0)
            ok = np.isfinite(half) & (centres <= t1 + 0.7 * (t2 - t1))
            if ok.sum() >= 3:
                xc, yc = centres[ok], half[ok]
                xm, ym = float(xc.mean()), float(yc.mean())
                sxx = float(((xc - xm) ** 2).sum())
                slope = float(((xc - xm) * (yc - ym)).sum()) / sxx if sxx > 0.0 else 0.0
                r_of = (slope, ym - slope * xm)
        s_a, s_b = t1, t2
        r_a = r_b = r
        mx, my = float(mean[0]), float(mean[1])
        sux, suy = ux * sign, uy * sign
        ki = k_inv.tolist() if k_inv is not None else None
        for _ in range(max(1, iterations)):
            if r_of is not None:
                r_a = max(r_of[0] * s_a + r_of[1], 1.0)
                r_b = max(r_of[0] * s_b + r_of[1], 1.0)
            x = min(max((s_b - s_a) / (length_over_radius * math.sqrt(r_a * r_b)), 0.0), 1.0)
            cos_a = cos_b = math.sqrt(1.0 - x * x)
            if ki is not None:
                # Each cap is seen along its own ray: rebuild the caps in 3D (depth from the
                # apparent radius, in band radii) and take the angle of the axis to each ray.
                # Plain floats: a dozen tiny numpy calls per iteration would cost more.
                ray_a = _ray(ki, mx + s_a * sux, my + s_a * suy)
                ray_b = _ray(ki, mx + s_b * sux, my + s_b * suy)
                axis3 = [b / r_b - a / r_a for a, b in zip(ray_a, ray_b)]
                norm = math.sqrt(sum(c * c for c in axis3))
                if norm > 0.0:
                    cos_a = abs(sum(c * d for c, d in zip(axis3, ray_a))) / (
                        norm * math.sqrt(sum(d * d for d in ray_a)))
                    cos_b = abs(sum(c * d for c, d in zip(axis3, ray_b))) / (
                        norm * math.sqrt(sum(d * d for d in ray_b)))
            e_a, e_b = r_a * cos_a, r_b * cos_b
            s_a, s_b = t1 - radius_ratio * e_a, t2 - e_b
        center_s = sign * (s_a / r_a + s_b / r_b) / (1.0 / r_a + 1.0 / r_b)
        radius_px = 2.0 / (1.0 / r_a + 1.0 / r_b)
        caps_px = ((mx + s_a * sux, my + s_a * suy), (mx + s_b * sux, my + s_b * suy))
        cap_radii_px = (r_a, r_b)
    cx = float(mean[0] + center_s * ux)
    cy = float(mean[1] + center_s * uy)
    return BandGeometry(center_px=(cx, cy), width_px=width, length_px=s_hi - s_lo,
                        cap_ellipse_px=e_a, extent_px=(s_lo - center_s, s_hi - center_s),
                        radius_px=radius_px, caps_px=caps_px, cap_radii_px=cap_radii_px)
