"""Camera effects against their definitions, on synthetic images (no MuJoCo)."""
import math

import cv2
import numpy as np
import pytest
from sim_pkg.camera_effects import (CameraEffects, CameraPipeline, decode_rgb8,
                                    distortion_source_map, encode_lut, encode_rgb8, frame_dropped,
                                    jpeg_round_trip, pillbox_kernel, sensor_signal, subframe_steps)
from sim_pkg.simulator import camera_matrix

K = camera_matrix(640, 480, 60.0)
DT_S = 1.0 / (30.0 * 34)  # the physics step at 30 Hz (34 substeps)


def _pipeline(width: int = 64, height: int = 48, seed: int = 3, **keys) -> CameraPipeline:
    k = camera_matrix(width, height, 60.0)
    return CameraPipeline(CameraEffects(**keys), k, width, height, seed)


def _flat(value: float, width: int = 64, height: int = 48) -> np.ndarray:
    return np.full((height, width, 3), value, dtype=np.float32)


# --- noise ---------------------------------------------------------------------------------
@pytest.mark.parametrize('light, full_well_e, read_noise_e', [
    (0.25, 2000.0, 8.0),  # 500 e: the Gaussian draw of the Poisson statistics
    (0.01, 2000.0, 2.0),  # 20 e: the exact Poisson draw
])
def test_noise_mean_and_variance_are_poisson_plus_gaussian(light, full_well_e, read_noise_e):
    n = 300_000
    rng = np.random.default_rng(11)
    signal = sensor_signal(np.full(n, light, dtype=np.float32), full_well_e, read_noise_e, rng)
    electrons = signal.astype(np.float64) * full_well_e
    mean_e, var_e = light * full_well_e, light * full_well_e + read_noise_e ** 2
    # 5 standard errors of the mean and of the variance (kurtosis of Poisson included)
    assert abs(electrons.mean() - mean_e) < 5.0 * math.sqrt(var_e / n)
    var_se = var_e * math.sqrt(2.0 / n) + math.sqrt(mean_e / n)
    assert abs(electrons.var() - var_e) < 5.0 * var_se


def test_low_light_shot_noise_is_poisson():
    n = 200_000
    signal = sensor_signal(np.full(n, 2.0 / 1000.0, dtype=np.float32), 1000.0, 0.0,
                           np.random.default_rng(5))
    electrons = signal.astype(np.float64) * 1000.0
    assert np.allclose(electrons, np.round(electrons), atol=1e-3)  # whole electrons
    for k in range(5):  # P(k) = lambda^k e^-lambda / k!, lambda = 2
        p = 2.0 ** k * math.exp(-2.0) / math.factorial(k)
        assert abs(np.mean(np.round(electrons) == k) - p) < 5.0 * math.sqrt(p * (1 - p) / n)


def test_noise_is_seeded_per_frame():
    pipe = _pipeline(full_well_e=1000.0, read_noise_e=5.0)
    img = _flat(0.3)
    a, b, c = pipe.process(img, 7), pipe.process(img, 7), pipe.process(img, 8)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    other_seed = _pipeline(seed=4, full_well_e=1000.0, read_noise_e=5.0)
    assert other_seed.process(img, 7).tobytes() != a.tobytes()


# --- exposure, gain, clipping, gamma, white balance, vignetting ---------------------------
def test_gamma_round_trip_is_exact_for_every_8_bit_value():
    values = np.arange(256, dtype=np.uint8).reshape(1, 256, 1).repeat(3, axis=2)
    assert np.array_equal(encode_rgb8(decode_rgb8(values), encode_lut(None)), values)


def test_decode_is_the_srgb_standard():
    linear = decode_rgb8(np.array([[[0, 10, 128]], [[200, 255, 1]]], dtype=np.uint8))
    # IEC 61966-2-1: V <= 0.04045 -> V / 12.92, else ((V + 0.055) / 1.055) ^ 2.4
    expected = [[[0.0, 10 / 255 / 12.92, ((128 / 255 + 0.055) / 1.055) ** 2.4]],
                [[((200 / 255 + 0.055) / 1.055) ** 2.4, 1.0, 1 / 255 / 12.92]]]
    assert np.allclose(linear, expected, atol=1e-7)


def test_power_gamma_encoding():
    pipe = _pipeline(gamma=2.2)
    out = pipe.process(_flat(0.5), 1)
    assert np.all(out == round(255 * 0.5 ** (1 / 2.2)))  # 186


def test_exposure_and_gain_saturate_at_full_scale():
    assert np.all(_pipeline(exposure=2.0, gamma=1.0).process(_flat(0.6), 1) == 255)
    assert np.all(_pipeline(gain=3.0, gamma=1.0).process(_flat(0.5), 1) == 255)
    # the well saturates before the gain: gain 0.5 of a saturated pixel is half scale
    half = _pipeline(exposure=4.0, gain=0.5, gamma=1.0, full_well_e=1e6).process(_flat(0.5), 1)
    assert abs(half.astype(float).mean() - 127.5) <= 0.6
    below = _pipeline(exposure=0.5, gamma=1.0).process(_flat(0.6), 1)
    assert np.all(below == round(255 * 0.3))


def test_white_balance_gains_per_channel():
    out = _pipeline(white_balance=(1.2, 1.0, 0.8), gamma=1.0).process(_flat(0.4), 1)
    assert out[..., 0].max() == out[..., 0].min() == round(255 * 0.48)
    assert out[..., 1].max() == round(255 * 0.4)
    assert out[..., 2].max() == round(255 * 0.32)


@pytest.mark.parametrize('weight', [1.0, 0.5])
def test_vignetting_profile_is_cos4(weight):
    width, height = 640, 480
    pipe = _pipeline(width, height, vignetting=weight, gamma=1.0)
    out = pipe.process(_flat(0.9, width, height), 1).astype(float)
    f = 0.5 * height / math.tan(math.radians(30.0))
    for u, v in [(319.5, 239.5), (0, 0), (639, 479), (100, 400), (600, 20)]:
        theta = math.atan(math.hypot(u - 319.5, v - 239.5) / f)
        expected = 255 * 0.9 * ((1 - weight) + weight * math.cos(theta) ** 4)
        ui, vi = int(u), int(v)
        assert abs(out[vi, ui, 1] - expected) <= 1.0, (u, v)


# --- lens distortion -----------------------------------------------------------------------
D = (-0.3, 0.09, 0.0015, -0.001, 0.01)


def test_distortion_map_matches_opencv_projection():
    src = distortion_source_map(K, D, 640, 480)
    u, v = np.meshgrid(np.arange(0, 640, 7.0), np.arange(0, 480, 7.0))
    ideal = src[v.astype(int), u.astype(int)].reshape(-1, 2)
    rays = np.column_stack([(ideal[:, 0] - K[0, 2]) / K[0, 0], (ideal[:, 1] - K[1, 2]) / K[1, 1],
                            np.ones(len(ideal))])
    projected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array(D))
    error_px = np.abs(projected.reshape(-1, 2) - np.column_stack([u.ravel(), v.ravel()]))
    assert error_px.max() < 1e-9  # measured 2e-13 px


def test_distorted_image_puts_points_where_opencv_projects_them():
    width, height = 640, 480
    pipe = CameraPipeline(CameraEffects(distortion=D, gamma=1.0), K, width, height, 0)
    mx, my = pipe.margin_px
    assert mx > 0 and my > 0  # barrel corners see beyond the ideal image
    rw, rh = pipe.render_size
    ideal_px = np.array([(u, v) for u in range(-40, 700, 80) for v in range(-30, 520, 60)],
                        dtype=np.float64)
    yy, xx = np.mgrid[0:rh, 0:rw].astype(np.float32)
    ideal = np.zeros((rh, rw), np.float32)
    for u, v in ideal_px:  # Gaussian dots, sigma 2 px, in the ideal image with its margin
        ideal += np.exp(-((xx - u - mx) ** 2 + (yy - v - my) ** 2) / 8.0)
    out = pipe.process(np.repeat(ideal[..., None], 3, axis=2) * 0.9, 1)[..., 1].astype(float)
    rays = np.column_stack([(ideal_px - K[:2, 2]) / K[0, 0], np.ones(len(ideal_px))])
    expected, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array(D))
    expected = expected.reshape(-1, 2)
    checked = 0
    for ex, ey in expected:
        if not (8 <= ex < width - 8 and 8 <= ey < height - 8):
            continue
        x0, y0 = int(round(ex)), int(round(ey))
        win = out[y0 - 6:y0 + 7, x0 - 6:x0 + 7]
        win = np.where(win > 0.05 * win.max(), win, 0.0)
        gy, gx = np.mgrid[y0 - 6:y0 + 7, x0 - 6:x0 + 7]
        cx, cy = (win * gx).sum() / win.sum(), (win * gy).sum() / win.sum()
        assert math.hypot(cx - ex, cy - ey) < 0.1, (ex, ey, cx, cy)  # measured 0.051 px
        checked += 1
    assert checked >= 40
    # and back: OpenCV's undistortPoints of where a dot is found gives the ideal point
    found = expected[(expected[:, 0] > 8) & (expected[:, 0] < 632)][:5]
    back = cv2.undistortPoints(found.reshape(-1, 1, 2), K, np.array(D), P=K).reshape(-1, 2)
    ideal_in = ideal_px[(expected[:, 0] > 8) & (expected[:, 0] < 632)][:5]
    assert np.abs(back - ideal_in).max() < 0.1


def test_too_strong_distortion_is_refused():
    with pytest.raises(ValueError, match='cannot be inverted'):
        distortion_source_map(K, (2.0, -3.0, 0.0, 0.0, 0.0), 640, 480)


# --- defocus ------------------------------------------------------------------------------
@pytest.mark.parametrize('radius_px', [1.5, 2.5, 4.0])
def test_pillbox_is_a_disc_of_the_radius(radius_px):
    kernel = pillbox_kernel(radius_px)
    assert math.isclose(kernel.sum(), 1.0, rel_tol=1e-6)
    # the taps' area is the disc's (to the sub-sampling) and nothing lies beyond the radius
    area = (kernel > 0).sum()
    assert abs(area - math.pi * radius_px ** 2) < 2.0 * math.pi * radius_px + 1.0
    n = kernel.shape[0] // 2
    yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
    assert np.all(kernel[np.hypot(xx, yy) > radius_px + 0.75] == 0.0)
    full = kernel[np.hypot(xx, yy) < radius_px - 0.75]
    assert np.allclose(full, full.max())  # flat inside: a pillbox, not a Gaussian


def test_defocus_spreads_a_point_over_the_disc():
    pipe = _pipeline(41, 41, defocus_radius_px=5.0, gamma=1.0)
    img = np.zeros((41, 41, 3), np.float32)
    img[20, 20] = 1.0
    out = pipe.process(img * 200.0, 1)[..., 0].astype(float)  # 200 so the disc is > 1 unit
    lit = out > 0
    assert abs(lit.sum() - math.pi * 25.0) < 2 * math.pi * 5.0
    yy, xx = np.nonzero(lit)
    assert np.hypot(xx - 20, yy - 20).max() <= 5.0 + 0.75


# --- motion blur ---------------------------------------------------------------------------
@pytest.mark.parametrize('exposure_time_s', [1.0 / 120.0, 1.0 / 60.0, 0.02, 1.0 / 30.0])
def test_streak_length_is_the_motion_during_the_exposure(exposure_time_s):
    speed_px_s = 900.0
    steps = subframe_steps(exposure_time_s, DT_S, 34)
    assert steps[-1] == 33  # the last sub-frame is the frame instant
    xx = np.arange(200, dtype=np.float64)
    profile = np.zeros(200)
    for k in steps:  # a bright dot (sigma 0.5 px) at the physics step k's end
        x = 20.0 + speed_px_s * (k + 1) * DT_S
        profile += np.exp(-(xx - x) ** 2 / 0.5)
    profile /= len(steps)
    # the streak's length at half its plateau, with linear interpolation at both ends
    half = 0.5 * np.median(profile[profile > 0.5 * profile.max()])
    above = np.nonzero(profile >= half)[0]
    i0, i1 = above[0], above[-1]
    left = i0 - (profile[i0] - half) / (profile[i0] - profile[i0 - 1])
    right = i1 + (profile[i1] - half) / (profile[i1] - profile[i1 + 1])
    expected_px = speed_px_s * exposure_time_s
    assert abs((right - left) - expected_px) < 1.5, (right - left, expected_px)


def test_subframes_cover_the_exposure():
    for exposure_time_s in (0.001, 0.005, 0.01, 0.02, 1.0 / 30.0):
        steps = subframe_steps(exposure_time_s, DT_S, 34)
        stride = 2
        assert all(b - a == stride for a, b in zip(steps, steps[1:]))
        covered_s = len(steps) * stride * DT_S
        assert abs(covered_s - exposure_time_s) <= stride * DT_S / 2 + 1e-12 or len(steps) == 1
        assert steps[0] >= 0


# --- JPEG and drops ------------------------------------------------------------------------
def test_jpeg_artefacts_are_bounded_and_grow_with_compression():
    yy, xx = np.mgrid[0:240, 0:320]
    img = np.stack([100 + 80 * np.sin(xx / 30.0), 90 + 60 * np.cos(yy / 25.0),
                    np.full(xx.shape, 120.0)], axis=2)
    img[80:160, 100:140] = (20, 200, 40)  # a band-like block with sharp edges
    img = np.clip(img, 0, 255).astype(np.uint8)
    errors = {}
    for q in (95, 75, 40, 10):
        out = jpeg_round_trip(img, q)
        assert out.shape == img.shape and out.dtype == np.uint8
        mse = np.mean((out.astype(float) - img) ** 2)
        errors[q] = 10 * math.log10(255 ** 2 / mse)
    assert not np.array_equal(jpeg_round_trip(img, 95), img)  # the artefacts are there
    assert errors[95] > errors[75] > errors[40] > errors[10]
    assert errors[75] > 38.0 and errors[10] > 27.0  # measured PSNR 40.7 and 29.9 dB


def test_jpeg_is_the_last_step_of_the_pipeline():
    img = _flat(0.2, 64, 48)
    img[10:30, 20:40] = 0.9
    plain = _pipeline(gamma=1.0).process(img, 1)
    assert np.array_equal(_pipeline(gamma=1.0, jpeg_quality=50).process(img, 1),
                          jpeg_round_trip(plain, 50))


def test_drop_rate_and_determinism():
    n = 20_000
    drops = [frame_dropped(9, i, 0.1) for i in range(1, n + 1)]
    rate = sum(drops) / n
    assert abs(rate - 0.1) < 5.0 * math.sqrt(0.1 * 0.9 / n)
    assert drops == [frame_dropped(9, i, 0.1) for i in range(1, n + 1)]
    assert drops != [frame_dropped(10, i, 0.1) for i in range(1, n + 1)]
    assert not any(frame_dropped(9, i, 0.0) for i in range(1, 1000))
    # independent frames: the chance that a drop follows a drop is the drop rate
    follow = [b for a, b in zip(drops, drops[1:]) if a]
    assert abs(np.mean(follow) - 0.1) < 5.0 * math.sqrt(0.1 * 0.9 / len(follow))


def test_defaults_are_off():
    assert not CameraEffects().image_effects_on
    assert CameraEffects(gamma=2.2).image_effects_on
    assert CameraEffects(exposure_time_s=0.01).image_effects_on
    assert not CameraEffects(drop_probability=0.5).image_effects_on  # no image change
