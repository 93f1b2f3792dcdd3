"""The ROS 2 message types of the distribution uuvctl targets (Jazzy), as
rosbags' type store: one for bags, the live view and the controller's
odometry decoding."""

from __future__ import annotations

import functools


@functools.cache
def typestore():
    """rosbags' type store of ROS 2 Jazzy (built once: it is constant)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)
