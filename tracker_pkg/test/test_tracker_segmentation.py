"""Unit tests of stage 1 (HSV threshold, red wrap-around, clean-up, blobs) and stage 2."""
import cv2
import numpy as np
import pytest
from tracker_pkg.core.segmentation import (clean_mask, find_blobs, HsvRange, long_axis_of_corners,
                                           rgb_to_hsv, segment, threshold_hsv)
from tracker_pkg.core.virtual_marker import detect_virtual_marker, draw_vrbr, vrbr_corners


def _hsv_pixel(h, s, v):
    return cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2RGB)[0, 0]


def test_threshold_plain_range_keeps_only_inside_hues():
    hues = np.arange(0, 180, dtype=np.uint8)
    hsv = np.stack([hues, np.full(180, 200, np.uint8), np.full(180, 200, np.uint8)], -1)
    mask = threshold_hsv(hsv[None], HsvRange(40, 80, 100, 255, 100, 255))[0]
    assert np.array_equal(np.nonzero(mask)[0], np.arange(40, 81))


def test_red_hue_range_wraps_around_zero():
    hues = np.arange(0, 180, dtype=np.uint8)
    hsv = np.stack([hues, np.full(180, 200, np.uint8), np.full(180, 200, np.uint8)], -1)
    r = HsvRange(170, 10, 100, 255, 100, 255)
    assert r.wraps and r.contains_hue(175) and r.contains_hue(3) and not r.contains_hue(90)
    mask = threshold_hsv(hsv[None], r)[0]
    expected = np.concatenate([np.arange(0, 11), np.arange(170, 180)])
    assert np.array_equal(np.nonzero(mask)[0], expected)


def test_saturation_and_value_bounds_apply():
    hsv = np.array([[[60, 50, 200], [60, 200, 20], [60, 200, 200]]], np.uint8)
    mask = threshold_hsv(hsv, HsvRange(40, 80, 100, 255, 40, 255))
    assert mask.tolist() == [[0, 0, 255]]


def test_open_removes_specks_but_keeps_blob():
    mask = np.zeros((60, 60), np.uint8)
    mask[10:30, 10:40] = 255
    mask[50, 50] = 255
    cleaned = clean_mask(mask, 'open', 3)
    assert cleaned[50, 50] == 0 and cleaned[20, 20] == 255
    assert clean_mask(mask, 'none', 3) is mask
    with pytest.raises(ValueError):
        clean_mask(mask, 'blur', 3)
    assert clean_mask(mask, 'erode', 3).sum() < mask.sum() < clean_mask(mask, 'dilate', 3).sum()


def test_blobs_area_threshold_and_order():
    mask = np.zeros((100, 200), np.uint8)
    mask[10:20, 10:19] = 255      # 9 x 10 pixels: contour area 72 < 90
    mask[40:60, 20:60] = 255      # large
    mask[40:55, 120:140] = 255    # medium
    blobs = find_blobs(mask, 90.0)
    assert len(blobs) == 2
    assert blobs[0].area_px > blobs[1].area_px
    assert blobs[0].centroid_px == pytest.approx((39.5, 49.5), abs=0.01)
    assert blobs[0].length_px >= blobs[0].width_px
    assert abs(blobs[0].axis_direction[0]) == pytest.approx(1.0, abs=1e-6)
    assert find_blobs(mask, 1e6) == []


def test_long_axis_of_rotated_rectangle():
    corners = vrbr_corners((50.0, 50.0), (np.cos(0.3), np.sin(0.3)), 40.0, 10.0)
    ax = long_axis_of_corners(corners)
    assert abs(ax[0] * np.cos(0.3) + ax[1] * np.sin(0.3)) == pytest.approx(1.0, abs=1e-9)


def test_segment_finds_coloured_rectangle():
    rgb = np.full((120, 160, 3), (200, 120, 130), np.uint8)
    rgb[50:70, 30:90] = _hsv_pixel(60, 220, 200)
    blobs = segment(rgb, HsvRange(40, 80, 100, 255, 40, 255))
    assert len(blobs) == 1 and blobs[0].centroid_px == pytest.approx((59.5, 59.5), abs=0.01)
    assert rgb_to_hsv(rgb).shape == rgb.shape


def test_vrbr_drawn_and_redetected_at_its_centre():
    rgb = np.full((200, 200, 3), 128, np.uint8)
    corners = vrbr_corners((97.3, 101.6), (np.cos(1.0), np.sin(1.0)), 60.0, 16.0)
    draw_vrbr(rgb, corners, (0, 0, 255))
    vm = detect_virtual_marker(rgb, HsvRange(115, 125, 200, 255, 200, 255), 100.0)
    assert vm is not None
    assert vm.area_px == pytest.approx(60 * 16, rel=0.1)
    assert vm.centroid_px == pytest.approx((97.3, 101.6), abs=0.6)
    assert detect_virtual_marker(rgb, HsvRange(115, 125, 200, 255, 200, 255), 5000.0) is None
