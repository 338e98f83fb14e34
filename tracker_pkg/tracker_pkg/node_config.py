"""
The tracker node's parameters: one table of names, defaults, descriptions and ranges.

Pure (no rclpy): tracker_node declares every entry of PARAMETERS through
`common_pkg.node_kit` (which checks each given value with the same specs), then calls
node_config_from_values, which checks the values again (for callers without a node, such as
``retrack_bag --params-file``) and builds the typed NodeConfig with its TrackerConfig. The
defaults here are the ones shipped in config/tracker_node.yaml (a test keeps the two the
same).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import re
from typing import Any, Mapping

from common_pkg.contract import (CAMERA_INFO_TOPIC, DEFAULT_BAND_RGB_PSM2, IMAGE_TOPIC,
                                 OPTICAL_FRAME, PSM, PSM2, TRACKER_OVERLAY_TOPIC,
                                 TRACKER_POSE_COV_TOPIC, tracker_pose_cov_topic,
                                 TRACKER_POSE_TOPIC, tracker_pose_topic, TRACKER_STATUS_TOPIC,
                                 tracker_status_topic)
from common_pkg.errors import ParameterError, YamlInputError
from common_pkg.params import check_values, ParamSpec
from common_pkg.yaml_io import load_yaml
from tracker_pkg.compressed_image import IMAGE_TRANSPORTS
from tracker_pkg.core.estimator import EstimatorConfig, PARTIAL_POLICIES
from tracker_pkg.core.instruments import band_hsv_for_rgb, check_distinct_colours
from tracker_pkg.core.motion_filter import FilterConfig
from tracker_pkg.core.projection import load_calibration, PROJECTIONS
from tracker_pkg.core.segmentation import HsvRange, MORPH_OPS
from tracker_pkg.core.tracker import (AXIS_SOURCES, CENTRE_MODELS, DEPTH_SOURCES, METHODS,
                                      TrackerConfig)
from tracker_pkg.errors import CalibrationError, TrackerConfigError
from tracker_pkg.stereo_config import (STEREO_PARAMETERS, stereo_settings_from_values,
                                       STEREO_TOPIC_PARAMETERS, StereoSettings)

_D = TrackerConfig()
_E = EstimatorConfig()
_F = _E.motion


# The instruments the tracker knows: PSM1 with the flat parameters (band_*, pose_topic, ...),
# every other arm with its own, prefixed by its name (PSM2.band_h_min, PSM2.pose_topic, ...;
# nested under PSM2: in a params file). Defaults: the contract's topics and band colours.
OTHER_ARMS = (PSM2,)
INSTRUMENT_NAMES = (PSM, *OTHER_ARMS)
_OTHER_BAND_RGB = {PSM2: DEFAULT_BAND_RGB_PSM2}
_BAND_FIELDS = ('h_min', 'h_max', 's_min', 's_max', 'v_min', 'v_max')


def _arm_parameters(arm: str) -> tuple[ParamSpec, ...]:
    """Return an arm's own band window and topics, defaults from the contract."""
    band = band_hsv_for_rgb(_OTHER_BAND_RGB[arm])
    hue = (0, 179)
    return (
        *(ParamSpec(f'{arm}.band_{f}', getattr(band, f), f"{arm}'s band {f.replace('_', ' ')} "
                    '(OpenCV units; hue 0..179, h_min > h_max wraps through 0)',
                    *(hue if f.startswith('h') else (0, 255))) for f in _BAND_FIELDS),
        ParamSpec(f'{arm}.pose_topic', tracker_pose_topic(arm), f"{arm}'s estimates"),
        ParamSpec(f'{arm}.pose_cov_topic', tracker_pose_cov_topic(arm),
                  f"{arm}'s filtered estimates with covariance"),
        ParamSpec(f'{arm}.status_topic', tracker_status_topic(arm), f"{arm}'s per-frame status"),
    )


PARAMETERS: tuple[ParamSpec, ...] = (
    # Topics and publishing.
    ParamSpec('image_topic', IMAGE_TOPIC, 'camera images (sensor-data QoS)'),
    ParamSpec('camera_info_topic', CAMERA_INFO_TOPIC, 'camera info (intrinsics K)'),
    ParamSpec('pose_topic', TRACKER_POSE_TOPIC, 'estimates (PoseStamped, reliable)'),
    ParamSpec('pose_cov_topic', TRACKER_POSE_COV_TOPIC,
              'filtered estimates with covariance (PoseWithCovarianceStamped, reliable)'),
    ParamSpec('status_topic', TRACKER_STATUS_TOPIC,
              'per-frame status: tracked, predicted or lost (DiagnosticStatus, reliable)'),
    ParamSpec('overlay_topic', TRACKER_OVERLAY_TOPIC, 'overlay images (rgb8)'),
    ParamSpec('frame_id', OPTICAL_FRAME,
              'frame of the estimates; empty: the image header frame'),
    ParamSpec('pose_queue_depth', 100, 'depth of the reliable pose publisher queue', 1, 10000),
    ParamSpec('frame_queue_size', 4,
              'frames waiting for the worker at most; a full queue drops the oldest (counted)',
              1, 100),
    ParamSpec('image_transport', 'raw',
              'raw: sensor_msgs/Image on image_topic; compressed: also image_topic + '
              '/compressed (sensor_msgs/CompressedImage, JPEG or PNG), as a constrained link '
              'carries it', choices=IMAGE_TRANSPORTS),
    ParamSpec('image_reliable', False,
              'subscribe to images reliably (lost fragments are sent again when the camera '
              'publishes reliably: for lossy links); false: best effort, the sensor-data QoS'),
    ParamSpec('publish_overlay', True, 'publish the overlay image'),
    ParamSpec('overlay_max_rate_hz', 10.0,
              'overlay publishing rate limit (wall clock); 0 = every frame', 0.0, 1000.0),
    ParamSpec('diagnostics_period_s', 1.0, 'period of /diagnostics', 0.05, 60.0),
    ParamSpec('opencv_threads', 1,
              'OpenCV worker threads (1: small regions gain nothing from more; 0: default)',
              0, 64),
    ParamSpec('calibration_file', '',
              'calibration YAML (depth_m, paper coefficients); empty: parameters only'),
    # The algorithm.
    ParamSpec('method', _D.method, 'paper (faithful) or fast (improved)', choices=METHODS),
    ParamSpec('band_h_min', _D.band_hsv.h_min,
              'band hue low bound (OpenCV 0..179); > band_h_max wraps through 0 (red)', 0, 179),
    ParamSpec('band_h_max', _D.band_hsv.h_max, 'band hue high bound', 0, 179),
    ParamSpec('band_s_min', _D.band_hsv.s_min, 'band saturation low bound', 0, 255),
    ParamSpec('band_s_max', _D.band_hsv.s_max, 'band saturation high bound', 0, 255),
    ParamSpec('band_v_min', _D.band_hsv.v_min, 'band value low bound', 0, 255),
    ParamSpec('band_v_max', _D.band_hsv.v_max, 'band value high bound', 0, 255),
    ParamSpec('min_area_px', _D.min_area_px, 'stage 1 contour area threshold (px)', 0.0, 1e7),
    ParamSpec('morph_op', _D.morph_op, 'morphological clean-up of the mask', choices=MORPH_OPS),
    ParamSpec('morph_kernel_px', _D.morph_kernel_px, 'clean-up kernel side (px)', 0, 31),
    ParamSpec('vm_length_px', _D.vm_length_px, 'V-RBR length (constant, px)', 1.0, 4096.0),
    ParamSpec('vm_width_px', _D.vm_width_px, 'V-RBR width (constant, px)', 1.0, 4096.0),
    ParamSpec('vm_min_area_px', _D.vm_min_area_px, 'stage 2 VM contour area threshold (px)',
              0.0, 1e7),
    ParamSpec('projection', _D.projection, 'pixels to position', choices=PROJECTIONS),
    ParamSpec('depth_m', _D.depth_m, 'working depth (m) when depth_source is fixed',
              1e-4, 100.0),
    ParamSpec('depth_source', _D.depth_source,
              'fixed (depth_m or calibration file), band_width (f R / r) or cylinder (the caps '
              'in 3D with perspective, core/mono_3d.py)',
              choices=DEPTH_SOURCES),
    ParamSpec('roi_margin_px', _D.roi_margin_px, 'fast: search margin around the last box',
              4, 4096),
    ParamSpec('axis_source', _D.axis_source, 'fast: axis from the band and shaft, or band only',
              choices=AXIS_SOURCES),
    ParamSpec('centre_model', _D.centre_model,
              'fast: cylinder (visible-cap correction) or centroid', choices=CENTRE_MODELS),
    ParamSpec('shaft_s_max', _D.shaft_s_max,
              'fast: shaft saturation high bound (Otsu may lower it)', 0, 255),
    ParamSpec('shaft_v_min', _D.shaft_v_min,
              'fast: shaft value low bound (lowered in dim light)', 0, 255),
    ParamSpec('axis_radius_widths', _D.axis_radius_widths,
              'fast: shaft pixels within this many band widths fit the axis', 0.5, 50.0),
    ParamSpec('band_length_m', _D.band_length_m, 'band length (m), the model', 1e-4, 1.0),
    ParamSpec('band_radius_m', _D.band_radius_m, 'band radius (m), the model', 1e-4, 1.0),
    ParamSpec('shaft_radius_m', _D.shaft_radius_m, 'shaft radius (m), the model', 1e-4, 1.0),
    ParamSpec('tip_min_contrast', _D.tip_min_contrast,
              'darkness contrast (0..255) that decides the tip side', 0.0, 255.0),
    ParamSpec('flip_confirm_frames', _D.flip_confirm_frames,
              'frames of contrary evidence before the direction flips', 1, 1000),
    ParamSpec('max_gap_frames', _D.max_gap_frames,
              'lost frames after which the direction history is forgotten', 0, 100000),
    # The motion filter and the gate.
    ParamSpec('filter_jerk_psd_px', _F.jerk_psd[0],
              'filter: white-jerk spectral density of u and v (px^2/s^5)', 1e-3, 1e12),
    ParamSpec('filter_jerk_psd_deg', _F.jerk_psd[2],
              'filter: white-jerk spectral density of the angle (deg^2/s^5)', 1e-3, 1e12),
    ParamSpec('filter_sigma_px', _F.measurement_sigma[0],
              'filter: measurement standard deviation of u and v (px)', 1e-3, 1e3),
    ParamSpec('filter_sigma_deg', _F.measurement_sigma[2],
              'filter: measurement standard deviation of the angle (deg)', 1e-3, 1e3),
    ParamSpec('filter_gate_px', _F.gate_px,
              'filter: a measurement farther from the prediction is refused (px; at least '
              '5 sigma)', 0.1, 4096.0),
    ParamSpec('filter_gate_angle_deg', _F.gate_angle_deg,
              'filter: an angle farther from the prediction is refused (deg; at least 5 sigma)',
              0.1, 180.0),
    ParamSpec('filter_max_coast_frames', _F.max_coast_frames,
              'filter: frames predicted without a measurement before the band is lost',
              0, 10000),
    ParamSpec('gate_area_factor', _E.area_factor,
              "a candidate's area within this factor of the band's (re-acquisition gate)",
              1.01, 100.0),
    ParamSpec('gate_min_radius_px', _E.min_gate_radius_px,
              'smallest candidate window around the prediction (px)', 1.0, 4096.0),
    ParamSpec('partial_policy', _E.partial_policy,
              'a band touching the image border: model (centre from its visible end and '
              'length) or refuse (coast on the prediction)', choices=PARTIAL_POLICIES),
    ParamSpec('partial_sigma_scale', _E.partial_sigma_scale,
              "a partial band's measurement standard deviation over a full band's",
              1.0, 100.0),
    # The instruments (core/instruments.py).
    ParamSpec('instruments', [PSM],
              f'the instruments tracked, each by its band colour: {PSM} (band_* and the '
              f'topics above) and {PSM2} ({PSM2}.band_*, {PSM2}.*_topic)',
              choices=INSTRUMENT_NAMES),
    *(spec for arm in OTHER_ARMS for spec in _arm_parameters(arm)),
    # The stereo mode (stereo_config.py).
    *STEREO_PARAMETERS,
)
PARAMETERS_BY_NAME = {p.name: p for p in PARAMETERS}


@dataclass(frozen=True)
class InstrumentConfig:
    """One instrument: its name (the topics' prefix), its tracker settings and its topics."""

    name: str
    tracker: TrackerConfig
    pose_topic: str
    pose_cov_topic: str
    status_topic: str


@dataclass(frozen=True)
class NodeConfig:
    """The tracker node's settings, typed."""

    image_topic: str
    camera_info_topic: str
    pose_topic: str
    pose_cov_topic: str
    status_topic: str
    overlay_topic: str
    frame_id: str
    pose_queue_depth: int
    frame_queue_size: int
    publish_overlay: bool
    overlay_max_rate_hz: float
    diagnostics_period_s: float
    opencv_threads: int
    calibration_file: str
    tracker: TrackerConfig
    estimator: EstimatorConfig = EstimatorConfig()
    image_transport: str = 'raw'
    image_reliable: bool = False
    # Every instrument tracked, in the order of the instruments parameter (PSM1's tracker is
    # `tracker` above, its topics the flat ones).
    instruments: tuple[InstrumentConfig, ...] = ()
    # mono (image_topic) or stereo (the pair of `stereo`, triangulated)
    camera_mode: str = 'mono'
    stereo: StereoSettings = StereoSettings()


_TOPIC_PARAMETERS = ('image_topic', 'camera_info_topic', 'pose_topic', 'pose_cov_topic',
                     'status_topic', 'overlay_topic',
                     *(f'{arm}.{t}' for arm in OTHER_ARMS
                       for t in ('pose_topic', 'pose_cov_topic', 'status_topic')))
# ROS 2 topic names: tokens of letters, digits and underscores (not starting with a digit)
# separated by single slashes, optionally absolute (leading /) or private (leading ~/).
_TOPIC_RE = re.compile(r'^(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


def check_topic_name(name: str, value: str) -> str:
    """
    Check a topic-name parameter and return it.

    :raises TrackerConfigError: naming the parameter, the value and the rule.
    """
    if not _TOPIC_RE.match(value) or '__' in value:
        raise TrackerConfigError(
            f'parameter {name} = {value!r} is not a valid ROS topic name: allowed tokens of '
            'letters, digits and single underscores (not starting with a digit) separated by '
            f"'/', e.g. {IMAGE_TOPIC}")
    return value


def node_config_from_values(values: Mapping[str, Any]) -> NodeConfig:
    """
    Build the node's typed config from parameter values (missing ones take the defaults).

    A calibration file, when given, sets the working depth (depth_m) and the paper's
    coefficients.

    :raises TrackerConfigError: an unknown name, a bad value or an unusable calibration file.
    """
    try:
        v, unknown = check_values(PARAMETERS, values)
    except ParameterError as exc:
        raise TrackerConfigError(str(exc)) from None
    if unknown:
        raise TrackerConfigError(f'unknown parameter(s): {", ".join(unknown)}')
    for name in (*_TOPIC_PARAMETERS, *STEREO_TOPIC_PARAMETERS):
        check_topic_name(name, v[name])
    band = HsvRange(v['band_h_min'], v['band_h_max'], v['band_s_min'], v['band_s_max'],
                    v['band_v_min'], v['band_v_max'])
    depth_m = v['depth_m']
    paper = _D.paper_calibration
    if v['calibration_file']:
        try:
            calibration = load_calibration(v['calibration_file'])
        except CalibrationError as exc:
            raise TrackerConfigError(f'parameter calibration_file: {exc}') from None
        paper = calibration.paper
        if calibration.depth_m is not None:
            depth_m = calibration.depth_m
    tracker = TrackerConfig(
        method=v['method'], band_hsv=band, min_area_px=v['min_area_px'], morph_op=v['morph_op'],
        morph_kernel_px=v['morph_kernel_px'], vm_length_px=v['vm_length_px'],
        vm_width_px=v['vm_width_px'], vm_colour_rgb=_D.vm_colour_rgb, vm_hsv=_D.vm_hsv,
        vm_min_area_px=v['vm_min_area_px'], projection=v['projection'], depth_m=depth_m,
        depth_source=v['depth_source'], paper_calibration=paper,
        roi_margin_px=v['roi_margin_px'], axis_source=v['axis_source'],
        centre_model=v['centre_model'], shaft_s_max=v['shaft_s_max'],
        shaft_v_min=v['shaft_v_min'], axis_radius_widths=v['axis_radius_widths'],
        band_length_m=v['band_length_m'], band_radius_m=v['band_radius_m'],
        shaft_radius_m=v['shaft_radius_m'], tip_min_contrast=v['tip_min_contrast'],
        flip_confirm_frames=v['flip_confirm_frames'], max_gap_frames=v['max_gap_frames'])
    try:
        tracker.validate()
    except TrackerConfigError as exc:
        raise TrackerConfigError(f'parameter {exc}') from None
    filt = FilterConfig(
        jerk_psd=(v['filter_jerk_psd_px'], v['filter_jerk_psd_px'], v['filter_jerk_psd_deg']),
        measurement_sigma=(v['filter_sigma_px'], v['filter_sigma_px'], v['filter_sigma_deg']),
        initial_rate_sigma=_F.initial_rate_sigma,
        initial_acceleration_sigma=_F.initial_acceleration_sigma,
        gate_px=v['filter_gate_px'], gate_angle_deg=v['filter_gate_angle_deg'],
        gate_sigmas=_F.gate_sigmas, max_coast_frames=v['filter_max_coast_frames'],
        default_dt_s=_F.default_dt_s, max_dt_s=_F.max_dt_s)
    estimator = EstimatorConfig(
        motion=filt, gate_radius_sigmas=_E.gate_radius_sigmas,
        min_gate_radius_px=v['gate_min_radius_px'], area_factor=v['gate_area_factor'],
        confirm_frames=_E.confirm_frames, partial_policy=v['partial_policy'],
        partial_sigma_scale=v['partial_sigma_scale'],
        depth_rel_sigma=_E.depth_rel_sigma)
    return NodeConfig(
        instruments=_instruments(v, tracker),
        image_topic=v['image_topic'], camera_info_topic=v['camera_info_topic'],
        pose_topic=v['pose_topic'], pose_cov_topic=v['pose_cov_topic'],
        status_topic=v['status_topic'], overlay_topic=v['overlay_topic'], frame_id=v['frame_id'],
        pose_queue_depth=v['pose_queue_depth'], frame_queue_size=v['frame_queue_size'],
        publish_overlay=v['publish_overlay'],
        overlay_max_rate_hz=v['overlay_max_rate_hz'],
        diagnostics_period_s=v['diagnostics_period_s'], opencv_threads=v['opencv_threads'],
        calibration_file=v['calibration_file'], tracker=tracker, estimator=estimator,
        image_transport=v['image_transport'], image_reliable=v['image_reliable'],
        camera_mode=v['camera_mode'], stereo=stereo_settings_from_values(v))


def _instruments(v: Mapping[str, Any], tracker: TrackerConfig) -> tuple[InstrumentConfig, ...]:
    """
    Return the instruments parameter's instruments, checked: no repeat, distinct colours.

    :raises TrackerConfigError: naming the parameter at fault.
    """
    names = list(v['instruments'])
    if len(set(names)) != len(names):
        raise TrackerConfigError(f'parameter instruments = {names!r} is invalid (a name '
                                 'repeats): allowed distinct names of '
                                 f'{", ".join(INSTRUMENT_NAMES)}')
    out = []
    for name in names:
        if name == PSM:
            out.append(InstrumentConfig(PSM, tracker, v['pose_topic'], v['pose_cov_topic'],
                                        v['status_topic']))
            continue
        band = HsvRange(*(v[f'{name}.band_{f}'] for f in _BAND_FIELDS))
        try:
            arm_tracker = tracker.with_changes(band_hsv=band)
        except TrackerConfigError as exc:
            raise TrackerConfigError(f'parameter {name}.{exc}') from None
        out.append(InstrumentConfig(name, arm_tracker, v[f'{name}.pose_topic'],
                                    v[f'{name}.pose_cov_topic'], v[f'{name}.status_topic']))
    clash = check_distinct_colours([(i.name, i.tracker.band_hsv) for i in out])
    if clash is not None:
        a, b = (('band_*' if n == PSM else f'{n}.band_*') for n in clash)
        raise TrackerConfigError(
            f'parameters {a} and {b}: the band colour windows of {clash[0]} and {clash[1]} '
            'overlap (hue, saturation and value ranges): a blob could be either instrument')
    topics = [t for i in out for t in (i.pose_topic, i.pose_cov_topic, i.status_topic)]
    if len(set(topics)) != len(topics):
        raise TrackerConfigError(f'parameters of instruments {", ".join(names)}: two '
                                 'instruments publish on the same topic')
    return tuple(out)


def tracker_config_from_values(values: Mapping[str, Any]) -> TrackerConfig:
    """Return the TrackerConfig of parameter values (e.g. a params file for retrack_bag)."""
    return node_config_from_values(values).tracker


def load_params_file(path: str, node_name: str = 'tracker_node') -> dict[str, Any]:
    """
    Read a ROS 2 params file (`/**:` or `<node_name>:`, then `ros__parameters:`).

    :raises TrackerConfigError: missing or unreadable file, or not in the params-file form.
    """
    if not Path(path).exists():
        raise TrackerConfigError(f'params file not found: {path}')
    try:
        data = load_yaml(path)
    except YamlInputError as exc:
        raise TrackerConfigError(f'cannot read params file: {exc}') from None
    if not isinstance(data, dict):
        raise TrackerConfigError(f'{path}: not a ROS 2 params file (expected /**: '
                                 'ros__parameters:)')
    values: dict[str, Any] = {}
    for key in ('/**', node_name, '/' + node_name):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            values.update(section['ros__parameters'])
    if not values and not any(isinstance(s, dict) and 'ros__parameters' in s
                              for s in data.values()):
        raise TrackerConfigError(f'{path}: not a ROS 2 params file (expected /**: '
                                 'ros__parameters:)')
    values.pop('use_sim_time', None)
    return flatten_parameters(values)


def flatten_parameters(values: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return nested parameter mappings flat, as ROS names them (PSM2.band_h_min)."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, f'{name}.'))
        else:
            flat[name] = value
    return flat
