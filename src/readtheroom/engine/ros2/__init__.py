"""The engine on ROS 2: a node that subscribes to a robot's camera topics and publishes
decisions (``node``), a bag player for tests and demos (``play``), message conversion
(``convert``) and the DDS environment (``env``). Importing this package does not import
rclpy; ``node`` and ``play`` do (the ``ros2`` extra)."""

from pathlib import Path

#: The sample params file: every parameter at its default (docs/ros2.md).
SAMPLE_PARAMS = Path(__file__).with_name("params.yaml")
