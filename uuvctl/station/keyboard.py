"""Keyboard teleop (``uuvctl keyboard``): keys held down become the stick
deflections and buttons of a pad layout (``pads/*.yaml``), so the keyboard
publishes the same Joy message a pad would and the controller cannot tell
them apart.

A terminal reports key presses, never releases: a held key arrives again
and again at the keyboard's repeat rate after a first delay. A key counts as
held until no repeat has arrived for ``first_hold`` after the press (the
keyboard's initial delay) or for ``hold`` after a repeat; then its DOF is
released. Pure logic, no terminal and no ROS here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from uuvctl.core.teleop import DOF_NAMES, PadMapping

#: key -> (DOF, sign): body FRD, the senses of the pad layouts' comments.
DOF_KEYS = {
    "w": ("surge", +1), "s": ("surge", -1),      # forward / back
    "d": ("sway", +1), "a": ("sway", -1),        # right / left
    "f": ("heave", +1), "r": ("heave", -1),      # down (dive) / up (rise)
    "l": ("roll", +1), "j": ("roll", -1),        # starboard down / port down
    "i": ("pitch", +1), "k": ("pitch", -1),      # nose up / down
    "e": ("yaw", +1), "q": ("yaw", -1),          # turn right / left
}
#: key -> button role, pressed once per key press.
ROLE_KEYS = {" ": "reset_attitude", "b": "log_interval", "m": "arm", "+": "gain_up", "=": "gain_up",
             "-": "gain_down"}
QUIT_KEYS = ("\x1b", "\x03", "\x04")  # Esc, Ctrl-C, Ctrl-D
HELP = """\
uuvctl keyboard: fly with the keys (a held key is a held stick)

  w / s   surge forward / back        i / k   pitch nose up / down
  a / d   sway left / right           j / l   roll port / starboard down
  r / f   heave up / down (dive)      q / e   yaw left / right

  space   A: reset the attitude setpoint to level
  b       B: start / stop a logging interval
  m       arm / disarm (Start + Back)
  + / -   stick gain up / down 10 % (Y / X)
  1 - 9, 0  stick deflection 10 - 90 %, 100 %   [now {deflection:.0%}]
  h       this help          Esc or Ctrl-C   quit
"""
MIN_JOY_AXES, MIN_JOY_BUTTONS = 8, 11  # the Linux joy_node message of an Xbox pad


@dataclasses.dataclass
class KeyHold:
    """Which DOF keys are held, from the characters a terminal delivers."""

    first_hold: float = 0.6  # s: the keyboard's delay before it starts repeating, and a margin
    hold: float = 0.1  # s: the repeat interval (25-40 Hz), and a margin

    def __post_init__(self):
        if not (0 < self.hold <= self.first_hold):
            raise ValueError("need 0 < hold <= first_hold")
        self._until: dict[str, float] = {}

    def key(self, key: str, now: float) -> None:
        """A character for a DOF key arrived at ``now``."""
        repeat = key in self._until and now <= self._until[key]
        self._until[key] = now + (self.hold if repeat else self.first_hold)
        # The opposite key of the same DOF wins at once.
        dof, sign = DOF_KEYS[key]
        for other, (d, s) in DOF_KEYS.items():
            if d == dof and s != sign:
                self._until.pop(other, None)

    def held(self, now: float) -> dict[str, int]:
        """DOF -> sign of the keys held at ``now``."""
        for k in [k for k, t in self._until.items() if now > t]:
            del self._until[k]
        return {DOF_KEYS[k][0]: DOF_KEYS[k][1] for k in self._until}

    def next_change(self) -> float | None:
        return min(self._until.values(), default=None)


def joy_size(pad: PadMapping) -> tuple[int, int]:
    """(axes, buttons) of the Joy message for ``pad``: at least joy_node's Xbox message."""
    n_buttons = max([pad.n_buttons, MIN_JOY_BUTTONS] + [i + 1 for combo in pad.buttons.values() for i in combo])
    return max(pad.n_axes, MIN_JOY_AXES), n_buttons


def joy_for(pad: PadMapping, command: dict[str, float], roles=()) -> tuple[list[float], list[int]]:
    """The Joy axes and buttons that make ``pad`` read ``command`` (DOF ->
    value in [-1, 1]) and press the buttons of ``roles``. Per DOF a stick
    axis is preferred, then a trigger, then a button (a button is all or
    nothing)."""
    n_axes, n_buttons = joy_size(pad)
    axes, buttons = [0.0] * n_axes, [0] * n_buttons
    for i in pad.triggers:
        axes[i] = 1.0  # released
    for dof, value in command.items():
        value = float(np.clip(value, -1.0, 1.0))
        if value == 0.0:
            continue
        terms = pad.dofs[DOF_NAMES.index(dof)]
        sticks = [t for t in terms if t.source == "axis" and t.index not in pad.triggers]
        # A trigger pressed by p in [0, 1] reads 1 - 2p: it adds -2 p scale.
        triggers = [t for t in terms if t.source == "axis" and t.index in pad.triggers and -t.scale * value > 0]
        pressable = [t for t in terms if t.source == "button" and t.scale * value > 0]
        if sticks:
            t = sticks[0]
            axes[t.index] = float(np.clip(value / t.scale, -1.0, 1.0))
        elif triggers:
            t = triggers[0]
            axes[t.index] = 1.0 - 2.0 * float(np.clip(-value / (2.0 * t.scale), 0.0, 1.0))
        elif pressable:
            buttons[pressable[0].index] = 1
    for role in roles:
        for i in pad.buttons.get(role, ()):
            buttons[i] = 1
    return axes, buttons
