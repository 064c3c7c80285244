"""ROS 2 launch file for perpetua's four nodes (ros2 launch, Jazzy).

    ros2 launch launch_scripts/perpetua.launch.py \
        perpetua_bin:=$PWD/target/release algorithm:=q_htn

The node programs are cargo binaries, not ament packages, so they run as
processes from `perpetua_bin`. Parameters come from params.yaml beside this
file; `algorithm` and `world_file` override it. The launch ends when the
physics ends its episode (duration_s) or on Ctrl-C. Written for Jazzy's
launch API; untested here, where ROS 2 cannot be installed (`perpetua
launch` does the same and is tested).
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, ExecuteProcess, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution

HERE = os.path.dirname(os.path.abspath(__file__))


def generate_launch_description():
    bin_dir = LaunchConfiguration('perpetua_bin')
    params = LaunchConfiguration('params_file')
    algorithm = LaunchConfiguration('algorithm')
    world = LaunchConfiguration('world_file')

    def node(program, name, *extra):
        return ExecuteProcess(
            cmd=[
                PathJoinSubstitution([bin_dir, program]),
                '--ros-args', '-r', f'__node:={name}', '--params-file', params,
                '-p', ['world_file:=', world], *extra,
            ],
            name=name,
            output='screen',
        )

    physics = node('physics', 'physics')
    controllers = [
        node('uav_controller', f'uav_controller_{i}', '-p', ['algorithm:=', algorithm]) for i in (0, 1)
    ]
    return LaunchDescription([
        DeclareLaunchArgument('perpetua_bin', default_value=os.path.join(HERE, '..', 'target', 'release')),
        DeclareLaunchArgument('params_file', default_value=os.path.join(HERE, 'params.yaml')),
        DeclareLaunchArgument('algorithm', default_value='q_htn'),
        DeclareLaunchArgument('world_file', default_value="''"),
        node('action_server', 'action_server'),
        *controllers,
        physics,
        RegisterEventHandler(OnProcessExit(target_action=physics, on_exit=[EmitEvent(event=Shutdown())])),
    ])
