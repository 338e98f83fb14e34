"""
The nodes of the pipeline, as data: one table read by run_pipeline and the launch file.

Both `launch_scripts/run_pipeline` (through `validation_pkg.pipeline.supervisor`) and
`share/validation_pkg/launch/pipeline.launch.py` build their processes from `pipeline_nodes()`,
so they start the same executables with the same parameter files and the same overrides:
the tracker's HSV range derived from the scenario's band colour (`tracker_overrides_for_band`)
and, for a stereo scenario (``camera.stereo``), the tracker's stereo mode and the kinematics
node's left-eye frame and baseline (`kinematics_overrides_for`), then the user's tracker
settings (`TrackerSettings`: method, params file, single overrides), all checked against
tracker_pkg's ParamSpec table before any process starts.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_SCENARIO, LEFT_OPTICAL_FRAME
from common_pkg.errors import ParameterError, YamlInputError
from common_pkg.params import check_values
from common_pkg.yaml_io import loads_yaml
from sim_pkg.errors import SimError
from sim_pkg.scenario import load_scenario, Scenario
from sim_pkg.stereo import StereoConfig
from tracker_pkg.errors import TrackerError
from tracker_pkg.node_config import (load_params_file, node_config_from_values, PARAMETERS,
                                     PARAMETERS_BY_NAME)
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.arms import (BAND_KEYS, other_arm_kinematics,
                                          tracker_overrides_for_arms)

# Half-width of the hue window the pipeline gives the tracker for another band colour
# (OpenCV hue units, 0..179). The rendered band's hue is its colour's hue to +-1 whatever the
# shading (measured on suture frames: green 64, red 0, blue 116 on every band pixel).
BAND_HUE_HALF_WIDTH = 12
# Saturation floor as a fraction of the band colour's own saturation (0..255). Shading keeps
# the rendered saturation within 1 % of the colour's (red band: 238-240 for 239), while the
# pink tissue, whose hue lies in the red window, reaches 120 at most: 0.6 x 239 = 143 keeps it
# out with margin, and a desaturating highlight still leaves the band's core above it.
BAND_S_MIN_FRACTION = 0.6
# Value floor as a fraction of the band colour's value (0..255): the band's dark side under
# the default light renders at 0.39 of it (80 of 204); 0.2 keeps it, the shipped green value
# floor of 40 for a value of 0.8.
BAND_V_MIN_FRACTION = 0.2
# tracker_node's stereo mode (both eyes in, paired by stamp, triangulated, poses in the left
# eye's optical frame), which a stereo scenario implies
TRACKER_STEREO_MODE = {'camera_mode': 'stereo'}


@dataclass(frozen=True)
class NodeSpec:
    """One node of the pipeline: what runs, with which parameter files and overrides."""

    name: str
    package: str
    executable: str
    params_files: tuple[str, ...]
    overrides: dict[str, object] = field(default_factory=dict)
    # Nodes that the others wait for: the pipeline ends when this one exits.
    drives_the_run: bool = False
    # The recorder is stopped last, so that it keeps what the others sent while stopping.
    stop_last: bool = False


# Fast DDS profile of every pipeline process (shared memory large enough for camera images).
DDS_PROFILE_FILE = 'validation_pkg/config/fastdds_profile.xml'
DDS_PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def params_file(package: str, executable: str) -> str:
    """Return the relative path of a node's installed parameter defaults."""
    return f'{package}/config/{executable}.yaml'


@dataclass(frozen=True)
class TrackerSettings:
    """
    What the user sets on the tracker for one run, above the band-colour derivation.

    Applied in this order, each above the one before: the shipped defaults, the HSV range of
    the scenario's band colour, `params_file`, `overrides`, `method`.
    """

    method: str | None = None                # 'fast' or 'paper'; None: the params' method
    params_file: str | None = None           # a ROS 2 params file of tracker_node
    overrides: Mapping[str, Any] = field(default_factory=dict)


def pipeline_nodes(scenario: str = DEFAULT_SCENARIO, duration_s: float = 0.0,
                   bag_dir: str | Path = 'bag', seed: int | None = None,
                   real_time_factor: float | None = None,
                   tracker: TrackerSettings = TrackerSettings()) -> list[NodeSpec]:
    """
    Return the pipeline's nodes in start order.

    The scenario is read here, so that the tracker gets the HSV range of its band colour
    (`tracker_overrides_for_band`) whoever starts the pipeline; the user's tracker settings
    go on top and are checked here (`tracker_parameters`).

    :param scenario: scenario name or path for the simulator.
    :param duration_s: sim time to run; 0 means the scenario's own duration.
    :param bag_dir: bag directory for the recorder (must not exist).
    :param seed: simulator seed override; None keeps the scenario's seed.
    :param real_time_factor: cap of sim time over wall time; 0 runs as fast as it can; None
        keeps the simulator's default (1.0).
    :param tracker: the user's tracker settings (method, params file, single overrides).
    :raises PipelineError: the scenario cannot be read, its band is too grey to track, or a
        tracker setting is unknown or invalid.
    """
    tracker_overrides = tracker_parameters(scenario, tracker)
    instruments = tracker_overrides.get('instruments', [])
    if scenario_stereo(scenario) is not None and len(instruments) > 1:
        # Refused here, before any node starts, rather than by the tracker at its start.
        raise PipelineError(f'scenario {scenario!r}: the stereo tracker tracks one instrument; '
                            f'the scenario has {len(instruments)} ({", ".join(instruments)})')
    # The simulator starts once every one of its reliable topics has a reader (the recorder)
    # and its image, camera info and joint states have two (their consumer and the recorder),
    # so nothing is published unheard however slow discovery is on a busy machine.
    sim_overrides: dict[str, object] = {'scenario': scenario, 'duration_s': float(duration_s),
                                        'min_readers': 1, 'min_stream_readers': 2}
    if seed is not None:
        sim_overrides['seed'] = int(seed)
    if real_time_factor is not None:
        sim_overrides['real_time_factor'] = float(real_time_factor)
    sim_time = {'use_sim_time': True}
    # the truth in the frame the tracker reports in: the left eye's in stereo
    kinematics_overrides = {**sim_time, **kinematics_overrides_for(scenario_stereo(scenario))}
    return [
        # The recorder keeps the wall clock, as `ros2 bag record` does by default: log times
        # are receive times, so their differences are real latencies.
        NodeSpec('recorder_node', 'validation_pkg', 'recorder_node',
                 (params_file('validation_pkg', 'recorder_node'),),
                 {'output': str(bag_dir)}, stop_last=True),
        NodeSpec('kinematics_node', 'validation_pkg', 'kinematics_node',
                 (params_file('validation_pkg', 'kinematics_node'),), kinematics_overrides),
        # one more per further arm (PSM2: psm_prefix PSM2; pipeline/arms.py)
        *(NodeSpec(name, 'validation_pkg', 'kinematics_node',
                   (params_file('validation_pkg', 'kinematics_node'),),
                   {**kinematics_overrides, **arm_overrides})
          for name, arm_overrides in other_arm_kinematics(scenario_file(scenario))),
        NodeSpec('tracker_node', 'tracker_pkg', 'tracker_node',
                 (params_file('tracker_pkg', 'tracker_node'),),
                 {**sim_time, **tracker_overrides}),
        NodeSpec('sim_node', 'sim_pkg', 'sim_node',
                 (params_file('sim_pkg', 'sim_node'),), sim_overrides, drives_the_run=True),
    ]


def tracker_overrides_for_band(band_rgb: Sequence[float]) -> dict[str, object]:
    """
    Return the tracker's HSV range for a scenario's band colour (OpenCV units).

    The shipped tracker defaults are tuned for the default green band and are kept for it.
    Another colour gets a hue window of +-BAND_HUE_HALF_WIDTH around its hue (a window that
    crosses 0 is given with band_h_min > band_h_max, which the tracker reads as wrapping), a
    saturation floor of BAND_S_MIN_FRACTION of its saturation and a value floor of
    BAND_V_MIN_FRACTION of its value, both up to 255.

    :raises ValueError: the colour is too grey (saturation < 0.3) to be told apart by hue.
    """
    rgb = tuple(float(c) for c in band_rgb)
    if all(abs(a - b) < 1e-6 for a, b in zip(rgb, DEFAULT_BAND_RGB)):
        return {}
    hue, saturation, value = colorsys.rgb_to_hsv(*rgb)
    if saturation < 0.3:
        raise ValueError(f'band colour {list(rgb)} is too grey to track by hue')
    h = round(hue * 180.0) % 180
    return {'band_h_min': (h - BAND_HUE_HALF_WIDTH) % 180,
            'band_h_max': (h + BAND_HUE_HALF_WIDTH) % 180,
            'band_s_min': int(round(BAND_S_MIN_FRACTION * saturation * 255.0)),
            'band_s_max': 255,
            'band_v_min': int(round(BAND_V_MIN_FRACTION * value * 255.0)),
            'band_v_max': 255}


def scenario_stereo(scenario: str) -> StereoConfig | None:
    """
    Return a scenario's stereo pair (``camera.stereo``), None for a mono camera.

    :raises PipelineError: naming the scenario, when it cannot be read.
    """
    try:
        return load_scenario(scenario).camera.stereo
    except SimError as err:
        raise PipelineError(f'scenario {scenario!r}: {err}') from None


def kinematics_overrides_for(stereo: StereoConfig | None) -> dict[str, object]:
    """
    Return the kinematics node's parameters for a camera: none for mono.

    In stereo the truth is published in the left eye's optical frame (where the tracker
    reports) with the eyes placed at the scenario's baseline, as the simulator places them.
    """
    if stereo is None:
        return {}
    return {'camera_frame': LEFT_OPTICAL_FRAME, 'stereo_baseline_m': float(stereo.baseline_m)}


def scenario_file(scenario: str) -> Scenario:
    """
    Return a scenario, loaded.

    :raises PipelineError: naming the scenario, when it cannot be read.
    """
    try:
        return load_scenario(scenario)
    except SimError as err:
        raise PipelineError(f'scenario {scenario!r}: {err}') from None


def scenario_tracker_overrides(scenario: str) -> dict[str, object]:
    """
    Return the tracker parameters a scenario implies: its band's HSV range, stereo mode.

    :raises PipelineError: naming the scenario, when it cannot be read or its band is grey.
    """
    try:
        loaded = load_scenario(scenario)
        overrides = tracker_overrides_for_band(loaded.band_rgb)
    except (SimError, ValueError) as err:
        raise PipelineError(f'scenario {scenario!r}: {err}') from None
    if loaded.camera.stereo is not None:
        overrides.update(TRACKER_STEREO_MODE)
    # two instruments: the list, and PSM2's band window when it is not the default blue
    green = {name: PARAMETERS_BY_NAME[name].default for name in BAND_KEYS}
    overrides.update(tracker_overrides_for_arms(loaded, tracker_overrides_for_band, green))
    return overrides


def parse_tracker_param(text: str) -> tuple[str, Any]:
    """
    Return (name, value) of a 'NAME=VALUE' override; the value is read as a YAML scalar.

    '3' is an int, '0.5' a float, 'true' a bool, 'paper' a string, '[1, 2]' a list: as in a
    params file. The name is checked against tracker_node's parameters.

    :raises PipelineError: no '=', an unknown name or a value that is not a YAML scalar.
    """
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise PipelineError(f'tracker parameter {text!r}: expected NAME=VALUE')
    if name not in PARAMETERS_BY_NAME:
        raise PipelineError(f'unknown tracker parameter {name!r} (known: '
                            f'{", ".join(sorted(PARAMETERS_BY_NAME))})')
    try:
        value = loads_yaml(raw, source=f'tracker parameter {name}') if raw.strip() else ''
    except YamlInputError as err:
        raise PipelineError(str(err)) from None
    if isinstance(value, dict):
        raise PipelineError(f'tracker parameter {name}: {raw!r} is a mapping, not a value')
    return name, '' if value is None else value


def tracker_parameters(scenario: str, settings: TrackerSettings = TrackerSettings()
                       ) -> dict[str, object]:
    """
    Return the tracker's overrides for a run: band-colour HSV range, then the user's settings.

    The result is checked as tracker_node will check it (ParamSpec table, HSV and model
    rules), so a bad value fails here, before any process starts, with one line.

    :raises PipelineError: naming the scenario, file or parameter at fault.
    """
    values: dict[str, object] = dict(scenario_tracker_overrides(scenario))
    if settings.params_file:
        try:
            from_file = load_params_file(settings.params_file)
        except TrackerError as err:
            raise PipelineError(f'--tracker-params: {err}') from None
        unknown = sorted(n for n in from_file if n not in PARAMETERS_BY_NAME)
        if unknown:
            raise PipelineError(f'{settings.params_file}: unknown tracker parameter(s) '
                                f'{", ".join(unknown)}')
        values.update(from_file)
    for name, value in settings.overrides.items():
        if name not in PARAMETERS_BY_NAME:
            raise PipelineError(f'unknown tracker parameter {name!r}')
        values[name] = value
    if settings.method is not None:
        values['method'] = settings.method
    try:
        node_config_from_values(values)
        # Lossless coercions applied (5 for a float parameter is passed as 5.0).
        checked, _ = check_values(PARAMETERS, values)
    except (TrackerError, ParameterError) as err:
        raise PipelineError(f'tracker settings: {err}') from None
    return {name: checked[name] for name in values}
