# The pipeline on the official ROS 2 Jazzy image: build with colcon, run with ros2 launch,
# score into a mounted folder.
#
#   docker build -f docker/Dockerfile -t instrument-tracking .
#   docker run --rm -v "$PWD/runs/docker:/out" instrument-tracking
#   docker run --rm -v "$PWD/runs/docker:/out" -e SCENARIO=circle -e DURATION=10 instrument-tracking
#
# The ROS message packages of the image are built against the system NumPy (1.x), so the
# Python dependencies come from Ubuntu and the ROS apt repository where they exist
# (OpenCV, Matplotlib, Pinocchio), and only MuJoCo and MCAP from PyPI, held to that NumPy.
FROM ros:jazzy-ros-base

ENV DEBIAN_FRONTEND=noninteractive \
    MUJOCO_GL=egl \
    PYTHONUNBUFFERED=1 \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-opencv python3-matplotlib python3-yaml \
        python3-zstandard python3-lz4 python3-colcon-common-extensions \
        ros-jazzy-pinocchio \
        libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri \
    && rm -rf /var/lib/apt/lists/*

COPY docker/requirements-docker.txt /tmp/requirements-docker.txt
RUN python3 -c 'import numpy; print("numpy==" + numpy.__version__)' > /tmp/constraints.txt \
    && pip3 install --no-cache-dir --break-system-packages -c /tmp/constraints.txt \
        -r /tmp/requirements-docker.txt

WORKDIR /ws
COPY common_pkg /ws/src/common_pkg
COPY bag_pkg /ws/src/bag_pkg
COPY sim_pkg /ws/src/sim_pkg
COPY tracker_pkg /ws/src/tracker_pkg
COPY validation_pkg /ws/src/validation_pkg
RUN . /opt/ros/jazzy/setup.sh && colcon build --event-handlers console_direct-

ENV SCENARIO=suture \
    DURATION=0
VOLUME /out
CMD ["bash", "-c", ". /opt/ros/jazzy/setup.sh && . /ws/install/setup.sh && rm -rf /out/bag && ros2 launch validation_pkg pipeline.launch.py scenario:=${SCENARIO} duration:=${DURATION} bag:=/out/bag && ros2 run validation_pkg score_bag /out/bag --out /out"]
