#!/usr/bin/env bash
# Entry point of the Docker image: source ROS and the workspace, then run the command.
set -e
# shellcheck disable=SC1091
source /opt/ros/jazzy/setup.bash
# shellcheck disable=SC1091
source /ws/ros2_ws/install/setup.bash
exec "$@"
