"""
Start the whole pipeline on a full ROS 2 install: ros2 launch validation_pkg pipeline.launch.py.

The same nodes, executables, parameter files and overrides (the tracker's HSV range for the
scenario's band colour and the tracker settings included) as launch_scripts/run_pipeline: both
are built by validation_pkg.pipeline.graph.pipeline_nodes. Arguments: scenario, duration (s of
sim time; 0 = the scenario's), bag (the bag directory to create), seed (-1 = the scenario's),
method (fast or paper; empty = the params' method), tracker_params (a ROS 2 params file of
tracker_node; empty = none), network (true: the UDP-only Fast DDS profile for nodes on
several computers, discovery on the subnet instead of this machine only, reliable images;
jumbo: the same with the profile for a link of MTU 9000).
The launch ends when the simulator finishes; score the recording with
`ros2 run validation_pkg score_bag BAG`.
"""
import os

from ament_index_python.packages import get_package_share_directory
from common_pkg.contract import DEFAULT_SCENARIO
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler,
                            SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from validation_pkg.pipeline.graph import (DDS_PROFILE_ENV, DDS_PROFILE_FILE, pipeline_nodes,
                                           TrackerSettings)
from validation_pkg.pipeline.network_run import (JUMBO_PROFILE_FILE, NETWORK_PROFILE_FILE,
                                                 TRANSPORT_NODES)


def _share_file(relative):
    package, _, rest = relative.partition('/')
    return os.path.join(get_package_share_directory(package), rest)


def _nodes(context):
    seed = int(LaunchConfiguration('seed').perform(context))
    method = LaunchConfiguration('method').perform(context)
    params = LaunchConfiguration('tracker_params').perform(context)
    specs = pipeline_nodes(
        scenario=LaunchConfiguration('scenario').perform(context),
        duration_s=float(LaunchConfiguration('duration').perform(context)),
        bag_dir=LaunchConfiguration('bag').perform(context),
        seed=None if seed < 0 else seed,
        tracker=TrackerSettings(method=method or None, params_file=params or None))
    actions = []
    network_value = LaunchConfiguration('network').perform(context).lower()
    network = network_value in ('true', '1', 'jumbo')
    if network:
        # Nodes on several computers: no shared memory, large UDP buffers (see the profile).
        profile = JUMBO_PROFILE_FILE if network_value == 'jumbo' else NETWORK_PROFILE_FILE
        actions += [SetEnvironmentVariable(DDS_PROFILE_ENV, _share_file(profile)),
                    SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')]
    for spec in specs:
        overrides = dict(spec.overrides)
        if network and spec.name in TRANSPORT_NODES:
            overrides['image_reliable'] = True  # as run_pipeline --network does
        node = Node(package=spec.package, executable=spec.executable, name=spec.name,
                    parameters=[_share_file(f) for f in spec.params_files] + [overrides],
                    output='screen')
        actions.append(node)
        if spec.drives_the_run:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=[EmitEvent(event=Shutdown(
                    reason=f'{spec.name} finished'))])))
    return actions


def generate_launch_description():
    """Return the pipeline's launch description."""
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value=DEFAULT_SCENARIO,
                              description='scenario name or YAML path'),
        DeclareLaunchArgument('duration', default_value='0.0',
                              description='sim time in seconds; 0 = the scenario duration'),
        DeclareLaunchArgument('bag', default_value='pipeline_bag',
                              description='bag directory to create'),
        DeclareLaunchArgument('seed', default_value='-1',
                              description='simulator seed; -1 = the scenario seed'),
        DeclareLaunchArgument('method', default_value='', choices=['', 'fast', 'paper'],
                              description="tracker method; empty = the params' method"),
        DeclareLaunchArgument('tracker_params', default_value='',
                              description='ROS 2 params file of tracker_node; empty = none'),
        DeclareLaunchArgument('network', default_value='false',
                              choices=['false', 'true', 'jumbo'],
                              description='true: the network Fast DDS profile and subnet '
                                          'discovery, for nodes on several computers; jumbo: '
                                          'the same for a link of MTU 9000 (8972-byte '
                                          'datagrams)'),
        # Shared memory large enough for camera images (see the profile's comment).
        SetEnvironmentVariable(DDS_PROFILE_ENV,
                               os.environ.get(DDS_PROFILE_ENV, _share_file(DDS_PROFILE_FILE))),
        OpaqueFunction(function=_nodes),
    ])
