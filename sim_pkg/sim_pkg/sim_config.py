"""
The sim node's parameters as data: names, defaults, ranges, validation, scenario overrides.

No ROS here: sim_node declares exactly these parameters (through `common_pkg.node_kit`, which
checks types and ranges with the same specs) and calls load_config_scenario(); the tests check
the same rules without a graph. What a spec cannot say is checked here: width and height 0,
an empty scenario name, a band colour that is neither all -1 nor 3 values in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from common_pkg.contract import DEFAULT_SCENARIO
from common_pkg.params import check_value, ParamSpec
from sim_pkg.compressed_image import DEFAULT_JPEG_QUALITY, IMAGE_TRANSPORTS
from sim_pkg.errors import ParameterError, ScenarioError
from sim_pkg.scenario import (load_scenario, MAX_IMAGE_SIDE_PX, MAX_RATE_HZ, parse_band_rgb,
                              Scenario)

MAX_DURATION_S = 86400.0
MAX_REAL_TIME_FACTOR = 1000.0
MAX_SEED = 2 ** 31 - 1
KEEP_BAND_RGB = (-1.0, -1.0, -1.0)  # the sentinel: keep the scenario's colour

PARAMETERS = (
    ParamSpec('scenario', DEFAULT_SCENARIO,
              'scenario name (share/sim_pkg/scenarios) or YAML path'),
    ParamSpec('duration_s', 0.0, "sim time to run, then exit 0 (0: the scenario's)",
              0.0, MAX_DURATION_S),
    ParamSpec('rate_hz', 0.0, "camera frame rate override (0: the scenario's)",
              0.0, MAX_RATE_HZ),
    ParamSpec('width', -1, "image width override in pixels (-1: the scenario's)",
              -1, MAX_IMAGE_SIDE_PX),
    ParamSpec('height', -1, "image height override in pixels (-1: the scenario's)",
              -1, MAX_IMAGE_SIDE_PX),
    ParamSpec('fovy_deg', 0.0, "vertical field of view override (0: the scenario's)",
              0.0, 170.0),
    ParamSpec('real_time_factor', 1.0,
              'cap on sim time per wall time (1: real time; 0: as fast as possible)',
              0.0, MAX_REAL_TIME_FACTOR),
    ParamSpec('seed', -1, "random seed override (-1: the scenario's)", -1, MAX_SEED),
    # -1 is the sentinel, so the spec's range is [-1, 1]; validate_config says the rest.
    ParamSpec('band_rgb', list(KEEP_BAND_RGB),
              "band colour override, 3 values in [0, 1] (all -1: the scenario's)",
              -1.0, 1.0, length=3),
    ParamSpec('publish_marker_mask', True,
              "publish the band's visibility truth (mono8 mask: 255 visible, 128 hidden, 0 "
              'elsewhere) with every image; two segmentation renders per frame'),
    ParamSpec('diagnostics_period_s', 1.0, 'wall-time period of /diagnostics', 0.05, 60.0),
    ParamSpec('start_delay_s', 0.5,
              'wall time between start-up and the first frame, so that running readers '
              'discover the publishers and miss nothing', 0.0, 60.0),
    ParamSpec('min_readers', 0,
              'after start_delay_s, also wait until every reliable topic (joint states, '
              'camera info, clock) has at least this many readers', 0, 100),
    ParamSpec('min_stream_readers', 0,
              'after start_delay_s, also wait until the image, the camera info and the PSM '
              'and ECM joint states each have at least this many readers (e.g. 2: their '
              'consumer and the recorder)', 0, 100),
    ParamSpec('reader_timeout_s', 10.0,
              'longest wait for min_readers before starting anyway (with a warning)',
              0.0, 600.0),
    ParamSpec('linger_s', 0.5,
              'least wall time to keep running after the last frame before exiting',
              0.0, 60.0),
    ParamSpec('ack_timeout_s', 10.0,
              'after the last frame, wait up to this long (wall time) for every reliable '
              'reader to acknowledge every message, then exit', 0.0, 600.0),
    ParamSpec('image_transport', 'raw',
              'raw: sensor_msgs/Image on the image topic; compressed: only a JPEG '
              'sensor_msgs/CompressedImage on the image topic + /compressed (for '
              'constrained links)', choices=IMAGE_TRANSPORTS),
    ParamSpec('jpeg_quality', DEFAULT_JPEG_QUALITY,
              'JPEG quality of image_transport compressed', 1, 100),
    ParamSpec('image_reliable', False,
              'images reliable, last 5 kept (lost fragments are sent again: for lossy links); '
              'false: best effort, the sensor-data QoS'),
    ParamSpec('publish_dvrk_topics', False,
              "also publish the dVRK's /PSM1/measured_cp (tool tip in PSM1_rcm) and "
              '/PSM1/setpoint_js (the commanded joints)'),
)
SPECS = {p.name: p for p in PARAMETERS}


@dataclass(frozen=True)
class SimNodeConfig:
    """Typed, validated sim node parameters."""

    scenario: str = DEFAULT_SCENARIO
    duration_s: float = 0.0
    rate_hz: float = 0.0
    width: int = -1
    height: int = -1
    fovy_deg: float = 0.0
    real_time_factor: float = 1.0
    seed: int = -1
    band_rgb: tuple[float, float, float] = KEEP_BAND_RGB
    publish_marker_mask: bool = True
    diagnostics_period_s: float = 1.0
    start_delay_s: float = 0.5
    min_readers: int = 0
    min_stream_readers: int = 0
    reader_timeout_s: float = 10.0
    linger_s: float = 0.5
    ack_timeout_s: float = 10.0
    image_transport: str = 'raw'
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    image_reliable: bool = False
    publish_dvrk_topics: bool = False


def config_from_values(values: Mapping[str, Any]) -> SimNodeConfig:
    """Return the typed config of parameter values (missing ones take the defaults)."""
    names = {f.name for f in fields(SimNodeConfig)}
    config = SimNodeConfig(**{k: v for k, v in values.items() if k in names})
    return replace(config, band_rgb=tuple(float(v) for v in config.band_rgb))


def validate_config(config: SimNodeConfig) -> None:
    """Raise ParameterError naming the first bad parameter, its value and what is allowed."""
    for spec in PARAMETERS:
        check_value(spec, getattr(config, spec.name))
    for name in ('width', 'height'):
        if getattr(config, name) == 0:
            raise ParameterError(f'parameter {name} = 0: an image needs at least 1 pixel '
                                 f"(-1 keeps the scenario's, else 1..{MAX_IMAGE_SIDE_PX})")
    if not config.scenario.strip():
        raise ParameterError(f'parameter scenario = {config.scenario!r} must name a scenario')
    rgb = list(config.band_rgb)
    if tuple(rgb) != KEEP_BAND_RGB:
        try:
            parse_band_rgb(rgb, 'band_rgb', 'parameter')
        except ScenarioError as exc:
            raise ParameterError(f'parameter band_rgb = {rgb!r}: 3 values in [0, 1] '
                                 f"(or all -1 for the scenario's) ({exc})") from None


def apply_overrides(scenario: Scenario, config: SimNodeConfig) -> Scenario:
    """Return the scenario with the config's overrides applied."""
    cam = scenario.camera
    cam = replace(
        cam,
        width=config.width if config.width > 0 else cam.width,
        height=config.height if config.height > 0 else cam.height,
        rate_hz=config.rate_hz if config.rate_hz > 0.0 else cam.rate_hz,
        fovy_deg=config.fovy_deg if config.fovy_deg > 0.0 else cam.fovy_deg,
    )
    changes: dict[str, Any] = {'camera': cam}
    if config.duration_s > 0.0:
        changes['duration_s'] = config.duration_s
    if config.seed >= 0:
        changes['seed'] = config.seed
    if tuple(config.band_rgb) != KEEP_BAND_RGB:
        changes['band_rgb'] = tuple(float(v) for v in config.band_rgb)
    return replace(scenario, **changes)


def load_config_scenario(config: SimNodeConfig) -> Scenario:
    """Validate the config, load its scenario and apply the overrides."""
    validate_config(config)
    try:
        scenario = load_scenario(config.scenario)
    except ScenarioError as exc:
        raise ParameterError(f'parameter scenario = {config.scenario!r}: {exc}') from exc
    return apply_overrides(scenario, config)
