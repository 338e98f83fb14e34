"""
The nodes of the pipeline, as data: one table read by run_pipeline and the launch file.

Both `launch_scripts/run_pipeline` (through `validation_pkg.pipeline.supervisor`) and
`share/validation_pkg/launch/pipeline.launch.py` build their processes from `pipeline_nodes()`,
so they start the same executables with the same parameter files and the same overrides,
the tracker's hue window for the scenario's band colour included.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_SCENARIO
from sim_pkg.errors import SimError
from sim_pkg.scenario import load_scenario
from validation_pkg.errors import PipelineError

# Half-width of the hue window the pipeline gives the tracker for another band colour
# (OpenCV hue units, 0..179).
BAND_HUE_HALF_WIDTH = 12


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


def pipeline_nodes(scenario: str = DEFAULT_SCENARIO, duration_s: float = 0.0,
                   bag_dir: str | Path = 'bag', seed: int | None = None,
                   real_time_factor: float | None = None) -> list[NodeSpec]:
    """
    Return the pipeline's nodes in start order.

    The scenario is read here, so that the tracker gets the hue window of its band colour
    (`tracker_overrides_for_band`) whoever starts the pipeline.

    :param scenario: scenario name or path for the simulator.
    :param duration_s: sim time to run; 0 means the scenario's own duration.
    :param bag_dir: bag directory for the recorder (must not exist).
    :param seed: simulator seed override; None keeps the scenario's seed.
    :param real_time_factor: cap of sim time over wall time; 0 runs as fast as it can; None
        keeps the simulator's default (1.0).
    :raises PipelineError: the scenario cannot be read, or its band is too grey to track.
    """
    tracker_overrides = scenario_tracker_overrides(scenario)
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
    return [
        # The recorder keeps the wall clock, as `ros2 bag record` does by default: log times
        # are receive times, so their differences are real latencies.
        NodeSpec('recorder_node', 'validation_pkg', 'recorder_node',
                 (params_file('validation_pkg', 'recorder_node'),),
                 {'output': str(bag_dir)}, stop_last=True),
        NodeSpec('kinematics_node', 'validation_pkg', 'kinematics_node',
                 (params_file('validation_pkg', 'kinematics_node'),), dict(sim_time)),
        NodeSpec('tracker_node', 'tracker_pkg', 'tracker_node',
                 (params_file('tracker_pkg', 'tracker_node'),),
                 {**sim_time, **tracker_overrides}),
        NodeSpec('sim_node', 'sim_pkg', 'sim_node',
                 (params_file('sim_pkg', 'sim_node'),), sim_overrides, drives_the_run=True),
    ]


def tracker_overrides_for_band(band_rgb: Sequence[float]) -> dict[str, object]:
    """
    Return the tracker's hue window for a scenario's band colour.

    The shipped tracker defaults are tuned for the default green band and are kept for it;
    another colour gets a window of +-BAND_HUE_HALF_WIDTH around its hue (a window that
    crosses 0 is given with band_h_min > band_h_max, which the tracker reads as wrapping).
    """
    rgb = tuple(float(c) for c in band_rgb)
    if all(abs(a - b) < 1e-6 for a, b in zip(rgb, DEFAULT_BAND_RGB)):
        return {}
    hue, saturation, _ = colorsys.rgb_to_hsv(*rgb)
    if saturation < 0.3:
        raise ValueError(f'band colour {list(rgb)} is too grey to track by hue')
    h = round(hue * 180.0) % 180
    return {'band_h_min': (h - BAND_HUE_HALF_WIDTH) % 180,
            'band_h_max': (h + BAND_HUE_HALF_WIDTH) % 180}


def scenario_tracker_overrides(scenario: str) -> dict[str, object]:
    """
    Return the tracker parameters a scenario implies (its band colour's hue window).

    :raises PipelineError: naming the scenario, when it cannot be read or its band is grey.
    """
    try:
        return tracker_overrides_for_band(load_scenario(scenario).band_rgb)
    except (SimError, ValueError) as err:
        raise PipelineError(f'scenario {scenario!r}: {err}') from None
