"""The Estimator on synthetic sequences: occlusion, a distractor, the border, re-acquisition."""
import cv2
import numpy as np
import pytest
from tracker_pkg.core.estimator import Estimator, EstimatorConfig, LOST, PREDICTED, TRACKED
from tracker_pkg.core.synthetic_scene import BAND_RGB, render_scene, SHAFT_RGB, SyntheticScene
from tracker_pkg.core.tracker import Tracker, TrackerConfig
from tracker_pkg.estimate_messages import parse_status_values, STATUS_KEYS, status_values

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
FLAT = TrackerConfig(centre_model='centroid')
DT_NS = 33_333_333


def _centre(i: int) -> tuple[float, float]:
    return (250.0 + 2.0 * i, 240.0 + 1.0 * i)


def _frame(i: int, hidden: bool = False, distractor: tuple[int, int] | None = None,
           centre: tuple[float, float] | None = None) -> np.ndarray:
    scene = SyntheticScene(center_px=centre or _centre(i), angle_deg=30.0,
                           band_rgb=SHAFT_RGB if hidden else BAND_RGB)
    rgb = render_scene(scene)
    if distractor is not None:
        # A band-coloured blob larger than the band: the plain tracker takes it.
        cv2.circle(rgb, distractor, 22, BAND_RGB, -1)
    return rgb


def _estimator() -> Estimator:
    return Estimator(Tracker(FLAT, K))


def test_a_short_occlusion_coasts_as_predicted_then_tracks_again():
    e = _estimator()
    out = [e.step(i * DT_NS, _frame(i, hidden=20 <= i < 24)) for i in range(30)]
    assert [o.status for o in out[:20]] == [TRACKED] * 20
    assert [o.status for o in out[20:24]] == [PREDICTED] * 4
    assert [o.status for o in out[24:]] == [TRACKED] * 6
    # Predicted poses follow the motion and carry a growing covariance.
    for i in range(20, 24):
        assert np.hypot(*(np.array(out[i].pose_uv_angle[:2]) - _centre(i))) < 2.0
    sig = [out[i].filtered.sigma()[0] for i in range(19, 24)]
    assert np.all(np.diff(sig) > 0)
    assert out[19].confidence > out[23].confidence > 0.0
    assert all(o.covariance_6x6 is not None and len(o.covariance_6x6) == 36 for o in out)


def test_a_long_occlusion_is_lost_with_no_pose_and_comes_back_confirmed():
    e = _estimator()
    out = [e.step(i * DT_NS, _frame(i, hidden=10 <= i < 25)) for i in range(30)]
    lost = [i for i, o in enumerate(out) if o.status == LOST]
    assert lost and lost[0] == 10 + e.config.motion.max_coast_frames
    assert all(out[i].pose_uv_angle is None and out[i].confidence == 0.0 for i in lost)
    # Re-acquisition: the first frame back is tentative, the next is confirmed (within 2).
    assert out[25].status == LOST and out[25].refused_reason.startswith('tentative')
    assert out[26].status == TRACKED


def test_a_distractor_while_the_band_hides_is_never_taken():
    e = _estimator()
    far = (520, 100)
    out = []
    for i in range(40):
        hidden = 15 <= i < 30
        distractor = far if i >= 12 else None
        out.append(e.step(i * DT_NS, _frame(i, hidden=hidden, distractor=distractor)))
    # The plain tracker takes the larger distractor blob.
    assert Tracker(FLAT, K).track(_frame(20, hidden=True, distractor=far)).found
    for i in range(15, 30):
        o = out[i]
        if o.pose_uv_angle is not None:
            assert np.hypot(*(np.array(o.pose_uv_angle[:2]) - far)) > 100.0, i
    # When the band comes back beside the distractor, the band is taken again.
    assert out[39].status == TRACKED
    assert np.hypot(*(np.array(out[39].pose_uv_angle[:2]) - _centre(39))) < 2.0


def _sliding(i: int) -> np.ndarray:
    """Return frame i of a band sliding left at 6 px a frame until it leaves the image."""
    # Band length over shaft width as the model's (0.02 m over 2 x 0.0042 m).
    scene = SyntheticScene(center_px=(120.0 - 6.0 * i, 240.0), angle_deg=90.0,
                           band_length_px=14.0 * 0.02 / 0.0084)
    return render_scene(scene)


@pytest.mark.parametrize('policy', ['model', 'refuse'])
def test_a_band_on_the_image_border_is_partial(policy):
    e = Estimator(Tracker(FLAT, K), EstimatorConfig(partial_policy=policy))
    out = [e.step(i * DT_NS, _sliding(i)) for i in range(21)]
    cut = [i for i, o in enumerate(out) if o.raw.found and o.raw.partial]
    assert cut, 'the band never touched the border'
    assert all(not o.raw.partial for o in out[:cut[0]])
    for i in cut[:2]:
        o = out[i]
        truth_u = 120.0 - 6.0 * i
        # The visible part's own centre is off by half of what is cut.
        assert o.pose_uv_angle is not None
        assert abs(o.pose_uv_angle[0] - truth_u) < 2.5, (i, o.pose_uv_angle, truth_u)
        if policy == 'model':
            assert o.status == TRACKED and o.accepted
            assert o.refused_reason == 'partial: centre from the model'
        else:
            assert o.status == PREDICTED and not o.accepted
            assert o.refused_reason.startswith('partial')
    # Measured: the visible centroid is 8.5 px off on the third cut frame, the model 0.9 px.
    third = out[cut[2]]
    assert abs(third.raw.centroid_px[0] - (120.0 - 6.0 * cut[2])) > 3.0


def test_status_values_round_trip():
    e = _estimator()
    o = e.step(5 * DT_NS, _frame(0))
    values = dict(status_values(o))
    assert tuple(values) == STATUS_KEYS
    parsed = parse_status_values(values)
    assert parsed['stamp_ns'] == 5 * DT_NS and parsed['status'] == TRACKED
    assert parsed['u_px'] == pytest.approx(o.filtered.state[0, 0])
    with pytest.raises(ValueError, match='status'):
        parse_status_values({'stamp_ns': '1', 'status': 'maybe'})


def test_smoothed_estimates_keep_statuses_and_count():
    e = Estimator(Tracker(FLAT, K), keep_history=True)
    out = [e.step(i * DT_NS, _frame(i, hidden=10 <= i < 13)) for i in range(20)]
    smooth = e.smoothed()
    assert [s.status for s in smooth] == [o.status for o in out]
    err_f = [np.hypot(*(np.array(o.filtered.position_px) - _centre(i)))
             for i, o in enumerate(out)]
    err_s = [np.hypot(*(np.array(s.filtered.position_px) - _centre(i)))
             for i, s in enumerate(smooth)]
    assert np.mean(err_s[2:]) < np.mean(err_f[2:])


def test_the_paper_method_is_published_as_measured():
    e = Estimator(Tracker(FLAT.with_changes(method='paper'), K))
    plain = Tracker(FLAT.with_changes(method='paper'), K)
    for i in range(30):
        hidden = 10 <= i < 12
        # A jump the gate would refuse: the paper's method is published as it measured.
        centre = (500.0, 100.0) if i == 20 else None
        rgb = _frame(i, hidden=hidden, centre=centre)
        o, r = e.step(i * DT_NS, rgb), plain.track(rgb)
        assert o.raw.found == r.found
        if r.found:
            assert o.status == TRACKED and o.pose_uv_angle == (*r.centroid_px, r.angle_deg)
        else:
            assert o.status == LOST and o.pose_uv_angle is None


def test_a_band_half_hidden_in_front_is_refused_not_followed():
    e = _estimator()
    for i in range(12):
        e.step(i * DT_NS, _frame(i))
    rgb = _frame(12)
    # Something grey in front of the band's tip half: the visible centroid moves off.
    u, v = _centre(12)
    cv2.circle(rgb, (int(u + 12), int(v - 7)), 16, (205, 120, 135), -1)
    o = e.step(12 * DT_NS, rgb)
    assert o.raw.found and o.raw.band_area_px < 0.6 * e._area_px
    assert o.status == PREDICTED and o.refused_reason.startswith('occluded')
    assert np.hypot(*(np.array(o.pose_uv_angle[:2]) - _centre(12))) < 1.0
