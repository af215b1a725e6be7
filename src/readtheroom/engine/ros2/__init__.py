"""The engine on ROS 2: a node that subscribes to a robot's camera topics and publishes
decisions (``node``), a bag player for tests and demos (``play``), message conversion
(``convert``) and the DDS environment (``env``). Importing this package does not import
rclpy; ``node`` and ``play`` do (the ``ros2`` extra)."""
