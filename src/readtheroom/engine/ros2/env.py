"""Setting up and importing ROS 2 (the ``ros2`` extra) with one-line errors.

The PyPI wheels (``ros-jazzy-rclpy`` and friends) need no sourced workspace: their
``ros_wheels_bootstrapper.pth`` re-executes every Python of the venv once at start-up with
``LD_LIBRARY_PATH`` pointing at the bundled ``ros_*.libs`` folders, and rclpy finds its
rmw (Fast DDS, the only one installed) without ``AMENT_PREFIX_PATH`` or
``RMW_IMPLEMENTATION``. A system install (``/opt/ros/humble``) needs ``setup.bash``
sourced as usual. What this module adds is the part that must happen before a context is
initialised: which machines discovery reaches, and a clear error when rclpy is missing or
its shared libraries cannot be loaded.
"""

from __future__ import annotations

import logging
import os
from collections.abc import MutableMapping
from types import ModuleType

from readtheroom.errors import ConfigError, MissingExtraError

logger = logging.getLogger(__name__)


def restrict_discovery_to_localhost(environ: MutableMapping[str, str] | None = None) -> None:
    """Keep DDS discovery on this machine (tests; a robot that talks only to itself).

    Jazzy reads ``ROS_AUTOMATIC_DISCOVERY_RANGE``; Humble only knows ``ROS_LOCALHOST_ONLY``,
    which Jazzy still honours but warns about, so the latter is set only on Humble. Must run
    before ``rclpy.init``: the rmw reads these when the context's participant is created.
    """
    env = os.environ if environ is None else environ
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if env.get("ROS_DISTRO", "").lower() == "humble":
        env["ROS_LOCALHOST_ONLY"] = "1"


def check_domain_id(domain_id: int) -> int:
    """Domain ids map to UDP ports; 0..101 is the range safe on every platform."""
    if not 0 <= domain_id <= 101:
        raise ConfigError(f"--domain-id {domain_id} is out of range: use 0..101")
    return domain_id


def import_rclpy() -> ModuleType:
    """Import rclpy, or raise an error that says which extra or setup step is missing."""
    try:
        import rclpy
    except ImportError as err:
        text = str(err)
        if "cannot open shared object" in text or ".so" in text:
            # The wheels are there but their libraries are not on LD_LIBRARY_PATH: the
            # interpreter was started without site (python -S) or with the bootstrap
            # guard already set by a parent from another environment.
            raise ConfigError(
                f"rclpy is installed but its libraries do not load ({text.splitlines()[0]}): "
                "run the venv's own python without -S and without _ROS_WHEELS_BOOTSTRAP_COMPLETE "
                "set, or source /opt/ros/<distro>/setup.bash for a system install"
            ) from err
        raise MissingExtraError("the ROS 2 node", "ros2", "rclpy") from err
    return rclpy
