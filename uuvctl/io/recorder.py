"""The public import path of the recorder (``Recorder``, ``N_NUMERIC``),
which lives in :mod:`uuvctl.log.recorder`. This name is the same module
object, not a copy."""

import sys

from uuvctl.log import recorder

sys.modules[__name__] = recorder
