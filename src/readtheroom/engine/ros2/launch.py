"""A ``ros2 launch``-style launch description for robots that have ROS 2's ``launch``.

readtheroom is a pip package, not an ament package, so the node starts as a process
(``readtheroom ros2 run``) rather than a ``launch_ros`` ``Node(package=...)``::

    ros2 launch $(python -c 'import readtheroom.engine.ros2.launch as m; print(m.__file__)') \\
        params_file:=my_params.yaml lifecycle:=false

Importable without ``launch`` installed: :func:`node_command` (the command line) needs
nothing, and only :func:`generate_launch_description` imports ``launch``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

from readtheroom.engine.ros2.reference import SAMPLE_PARAMS
from readtheroom.errors import ConfigError


def node_command(
    params_file: str | Path = SAMPLE_PARAMS,
    *,
    lifecycle: bool = False,
    extra: tuple[str, ...] = (),
) -> list[str]:
    """``readtheroom ros2 run [--lifecycle] --ros-args --params-file FILE ...``."""
    exe = shutil.which("readtheroom")
    head = [exe] if exe else [sys.executable, "-m", "readtheroom.cli.main"]
    return [
        *head,
        "ros2",
        "run",
        *(["--lifecycle"] if lifecycle else []),
        "--ros-args",
        "--params-file",
        str(params_file),
        *extra,
    ]


def generate_launch_description() -> Any:
    """Arguments ``params_file`` (default: the sample, every parameter at its default,
    the ``geometric`` detector) and ``lifecycle`` (``true``: a managed node)."""
    try:
        from launch import LaunchDescription
        from launch.actions import DeclareLaunchArgument, ExecuteProcess
        from launch.conditions import IfCondition, UnlessCondition
        from launch.substitutions import LaunchConfiguration
    except ImportError as err:
        # Also PyPI's own `launch` (0.1.3, 2017), an unrelated project with that name.
        raise ConfigError(
            f"this launch file needs ROS 2's `launch` package ({err}): source "
            "/opt/ros/<distro>/setup.bash (or run the node directly: readtheroom ros2 run "
            "--ros-args --params-file FILE)"
        ) from err
    params = LaunchConfiguration("params_file")
    processes = [
        ExecuteProcess(
            cmd=[*node_command("PARAMS", lifecycle=managed)[:-1], params],
            output="screen",
            condition=(IfCondition if managed else UnlessCondition)(
                LaunchConfiguration("lifecycle")
            ),
        )
        for managed in (False, True)
    ]
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=str(SAMPLE_PARAMS)),
            DeclareLaunchArgument("lifecycle", default_value="false"),
            *processes,
        ]
    )
