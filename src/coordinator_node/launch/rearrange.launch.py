"""ros2 launch coordinator_node rearrange.launch.py [sim:=true] [real_time_factor:=1.0]

The whole node graph on a real Jazzy install: perception, actor and coordinator, plus the
PyBullet sim_bridge standing in for the Panda and the D415 when sim:=true (on the real cell,
franka_ros2 and realsense2_camera provide those interfaces instead).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    sim = LaunchConfiguration("sim")
    rtf = LaunchConfiguration("real_time_factor")
    arch = LaunchConfiguration("arch")
    return LaunchDescription([
        DeclareLaunchArgument("sim", default_value="true",
                              description="start sim_bridge as the robot and camera"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0"),
        DeclareLaunchArgument("arch", default_value="hetgnn",
                              description="coordinator network: hetgnn, gnn or nerp"),
        Node(package="sim_bridge", executable="sim_bridge", name="sim_bridge",
             parameters=[{"real_time_factor": rtf}], condition=IfCondition(sim),
             output="screen"),
        Node(package="perception_node", executable="perception", name="perception",
             output="screen"),
        Node(package="actor_node", executable="actor", name="actor", output="screen"),
        Node(package="coordinator_node", executable="coordinator", name="coordinator",
             parameters=[{"arch": arch}], output="screen"),
    ])
