# The real cell's image: ROS 2 Jazzy from apt (rclpy, ros2cli, launch, rosbag2), the rest of
# the stack from requirements/python.txt, the same pin list `make setup` installs here.
# Build:  docker build -t hetgnn-rearrange .
# Run:    docker run --rm -it --network host hetgnn-rearrange ros2 run coordinator_node coordinator
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# Ubuntu's apt packages move with the Jazzy base image; the Python stack below is pinned.
# build-essential: pybullet ships no cp312 wheel and builds from source.
# hadolint ignore=DL3008
RUN apt-get update && apt-get install -y --no-install-recommends \
        build-essential \
        cmake \
        libegl1 \
        libegl-mesa0 \
        libgl1-mesa-dri \
        libusb-1.0-0 \
        python3-colcon-common-extensions \
        python3-pip \
        python3-venv \
        ros-jazzy-launch-ros \
        ros-jazzy-ros2cli \
        ros-jazzy-ros2launch \
        ros-jazzy-rosbag2 \
        ros-jazzy-rosbag2-storage-mcap \
        ros-jazzy-rosidl-default-generators \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /ws
COPY requirements/python.txt requirements/python.txt
# A venv that still sees the apt ROS Python packages (rclpy, ament_index_python, ...).
RUN python3 -m venv --system-site-packages /opt/venv \
    && /opt/venv/bin/pip install --no-cache-dir -r requirements/python.txt
ENV PATH=/opt/venv/bin:$PATH \
    FASTRTPS_DEFAULT_PROFILES_FILE=/ws/config/fastdds.xml

COPY . .
WORKDIR /ws/ros2_ws
RUN . /opt/ros/jazzy/setup.bash \
    && colcon build --base-paths src --cmake-args -DBUILD_TESTING=OFF
WORKDIR /ws

COPY scripts/docker-entrypoint.sh /docker-entrypoint.sh
ENTRYPOINT ["/docker-entrypoint.sh"]
CMD ["bash"]
