"""The public import path of the quaternion math, which lives in
:mod:`uuvctl.base.quaternion` (below the model and the core, which both use
it). This name is the same module object, not a copy."""

import sys

from uuvctl.base import quaternion

sys.modules[__name__] = quaternion
