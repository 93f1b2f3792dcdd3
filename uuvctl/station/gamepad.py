"""A gamepad read through SDL2 (pysdl2, with the SDL2 library from the
pysdl2-dll wheel), exactly as the ROS 2 ``joy`` package's ``joy_node`` reads
it on Linux, so that a Joy message from either driver is the same message.

The rules, from joy_node's source (ros-drivers/joystick_drivers, ``joy.cpp``):

- axes: SDL's joystick axes in SDL's order, then two axes per hat;
  buttons: SDL's joystick buttons in SDL's order;
- an axis value ``v`` in [-32768, 32767] (-32768 read as -32767) is zeroed
  within ``deadzone * 32767`` of the centre, shifted towards it by that much
  outside, and scaled by ``-1 / ((1 - deadzone) * 32767)``: SDL's "forward"
  and "left" are negative, ROS's are positive, so a trigger at rest
  (-32768) reads +1 and fully pressed -1;
- a hat gives (left = +1 / right = -1, up = +1 / down = -1);
- the initial axis values are SDL's initial state of the device;
- the message is published on every button or hat event and on every axis
  change, and, with ``autorepeat_rate`` > 0, when ``1000 / autorepeat_rate``
  ms (integer ms) have passed since the last repeat or axis publish.
  ``coalesce_interval_ms`` is declared and checked, but in joy_node's loop the
  axis change that opens a coalescing window is published in the same pass
  (the repeat check right after the event reads the window's flag), so it
  merges nothing; the same loop is run here, so the messages are the same;
- a device that is unplugged empties the message and nothing more is
  published until it is plugged in again.

Beyond joy_node: the device is selected by index or by name (exact, else a
unique case-insensitive part of it), the connected devices can be listed,
and every open and unplug is logged. No ROS here: :class:`Gamepad` says when
to publish, the node in ``uuvctl.ros.joy_node`` publishes.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import queue
import time
from typing import Callable

SDL_RAW_MAX = 32767.0
DEADZONE, AUTOREPEAT_RATE, COALESCE_INTERVAL_MS = 0.05, 20.0, 1  # joy_node's defaults
IDLE_WAKE_MS = 200  # joy_node wakes this often when autorepeat is off


class GamepadError(RuntimeError):
    """SDL could not be loaded or initialised."""


def _sdl():
    """The sdl2 module, loading the SDL2 library shipped in pysdl2-dll."""
    # Headless: no window, no video device; joystick events arrive without focus.
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    os.environ.setdefault("PYSDL2_DLL_VERSION_WARNING", "0")
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Using SDL2 binaries from pysdl2-dll"
            import sdl2
    except ImportError as exc:
        raise GamepadError(f"SDL2 is not available ({exc}); install it with: pip install pysdl2 pysdl2-dll") from None
    return sdl2


@dataclasses.dataclass(frozen=True)
class JoySettings:
    """joy_node's parameters, with its defaults and its checks."""

    deadzone: float = DEADZONE
    autorepeat_rate: float = AUTOREPEAT_RATE  # Hz; 0 = publish on events only
    coalesce_interval_ms: int = COALESCE_INTERVAL_MS
    sticky_buttons: bool = False

    def __post_init__(self):
        # joy_node accepts deadzone 1.0, which divides by zero (NaN axes); refused here.
        if not (0.0 <= self.deadzone < 1.0):
            raise ValueError(f"deadzone: must be in [0, 1), got {self.deadzone}")
        if not (0.0 <= self.autorepeat_rate <= 1000.0):
            raise ValueError(f"autorepeat_rate: must be in [0, 1000] Hz, got {self.autorepeat_rate}")
        if isinstance(self.coalesce_interval_ms, bool) or int(self.coalesce_interval_ms) != self.coalesce_interval_ms \
                or self.coalesce_interval_ms < 0:
            raise ValueError(f"coalesce_interval_ms: must be a non-negative integer, got {self.coalesce_interval_ms}")

    @property
    def autorepeat_interval_ms(self) -> int:
        return int(1000.0 / self.autorepeat_rate) if self.autorepeat_rate > 0 else IDLE_WAKE_MS


def axis_value(raw: int, deadzone: float) -> float:
    """joy_node's convertRawAxisValueToROS: a raw SDL axis value to [-1, 1]."""
    v = float(max(int(raw), -32767))
    dz = SDL_RAW_MAX * deadzone
    v = v - dz if v > dz else v + dz if v < -dz else 0.0
    return v * (-1.0 / (1.0 - deadzone) / SDL_RAW_MAX)


def hat_axes(value: int) -> tuple[float, float]:
    """A hat's two axes: (left +1 / right -1, up +1 / down -1)."""
    sdl2 = _sdl()
    x = 1.0 if value & sdl2.SDL_HAT_LEFT else -1.0 if value & sdl2.SDL_HAT_RIGHT else 0.0
    y = 1.0 if value & sdl2.SDL_HAT_UP else -1.0 if value & sdl2.SDL_HAT_DOWN else 0.0
    return x, y


@dataclasses.dataclass(frozen=True)
class Device:
    index: int
    name: str
    axes: int
    buttons: int
    hats: int
    guid: str


def init_sdl():
    sdl2 = _sdl()
    if sdl2.SDL_Init(sdl2.SDL_INIT_JOYSTICK) != 0:
        raise GamepadError(f"SDL could not be initialised: {sdl2.SDL_GetError().decode(errors='replace')}")
    return sdl2


def list_devices() -> list[Device]:
    """The joysticks SDL sees now (SDL must be initialised: :func:`init_sdl`)."""
    sdl2 = _sdl()
    sdl2.SDL_JoystickUpdate()
    out = []
    for i in range(max(sdl2.SDL_NumJoysticks(), 0)):
        name = (sdl2.SDL_JoystickNameForIndex(i) or b"").decode(errors="replace")
        guid = ctypes.create_string_buffer(33)
        sdl2.SDL_JoystickGetGUIDString(sdl2.SDL_JoystickGetDeviceGUID(i), guid, 33)
        j = sdl2.SDL_JoystickOpen(i)
        counts = (sdl2.SDL_JoystickNumAxes(j), sdl2.SDL_JoystickNumButtons(j), sdl2.SDL_JoystickNumHats(j)) \
            if j else (-1, -1, -1)
        if j:
            sdl2.SDL_JoystickClose(j)
        out.append(Device(i, name, *counts, guid.value.decode()))
    return out


def select_device(devices: list[Device], wanted: int | str) -> Device | None:
    """The device at index ``wanted``, or named ``wanted`` (exact, else the
    only one whose name contains it, ignoring case)."""
    if isinstance(wanted, int):
        return next((d for d in devices if d.index == wanted), None)
    exact = [d for d in devices if d.name == wanted]
    if exact:
        return exact[0]
    part = [d for d in devices if wanted.lower() in d.name.lower()]
    return part[0] if len(part) == 1 else None


class Gamepad:
    """One SDL joystick, read as joy_node reads it (module docstring).

    Call :meth:`step` in a loop from one thread (the one that owns SDL); it
    waits for at most one event and returns True when a message is due, in
    :attr:`axes` and :attr:`buttons`. ``commands`` is an optional queue of
    callables run on the SDL thread before each wait (the virtual pad's
    inputs); :meth:`wake` makes a waiting :meth:`step` return early.
    """

    def __init__(self, settings: JoySettings = JoySettings(), device: int | str = 0,
                 log: Callable[[str], None] = print, clock: Callable[[], float] = time.monotonic):
        self.sdl = init_sdl()
        self.settings = settings
        self.device = device
        self.log = log
        self.clock = clock
        self.joystick = None
        self.instance_id = -1
        self.name = ""
        self.axes: list[float] = []
        self.buttons: list[int] = []
        self.publish_soon = False
        self.publish_soon_time = clock()
        self.last_publish = clock()
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self._wake_type = self.sdl.SDL_RegisterEvents(1)
        self._event = self.sdl.SDL_Event()
        self._waiting_logged = False

    @property
    def connected(self) -> bool:
        return self.joystick is not None

    def wake(self) -> None:
        """Thread-safe: end the current wait (SDL_PushEvent may be called from any thread)."""
        ev = self.sdl.SDL_Event()
        ev.type = self._wake_type
        self.sdl.SDL_PushEvent(ctypes.byref(ev))

    def run_later(self, fn: Callable[[], None]) -> None:
        """Thread-safe: run ``fn`` on the SDL thread at the next step."""
        self.commands.put(fn)
        self.wake()

    # -- joy_node's handlers ------------------------------------------------------
    def _open(self, index: int) -> None:
        sdl2 = self.sdl
        j = sdl2.SDL_JoystickOpen(index)
        if not j:
            self.log(f"unable to open joystick {index}: {sdl2.SDL_GetError().decode(errors='replace')}")
            return
        n_axes, n_buttons, n_hats = (sdl2.SDL_JoystickNumAxes(j), sdl2.SDL_JoystickNumButtons(j),
                                     sdl2.SDL_JoystickNumHats(j))
        if min(n_axes, n_buttons, n_hats) < 0:
            self.log(f"joystick {index}: cannot read its axes, buttons or hats")
            sdl2.SDL_JoystickClose(j)
            return
        self.joystick, self.instance_id = j, sdl2.SDL_JoystickInstanceID(j)
        self.name = (sdl2.SDL_JoystickName(j) or b"").decode(errors="replace")
        self.buttons = [0] * n_buttons
        self.axes = [0.0] * (n_axes + 2 * n_hats)
        state = ctypes.c_int16()
        for i in range(n_axes):
            if sdl2.SDL_JoystickGetAxisInitialState(j, i, ctypes.byref(state)):
                self.axes[i] = axis_value(state.value, self.settings.deadzone)
        self._waiting_logged = False
        self.log(f"opened joystick {index}: {self.name} ({n_axes} axes, {n_hats} hats, {n_buttons} buttons), "
                 f"deadzone {self.settings.deadzone:g}")

    def _device_added(self) -> None:
        if self.joystick is not None:
            return
        devices = list_devices()
        dev = select_device(devices, self.device)
        if dev is None:
            if not self._waiting_logged:
                names = ", ".join(f"{d.index}: {d.name}" for d in devices) or "none"
                self.log(f"waiting for joystick {self.device!r} (connected: {names})")
                self._waiting_logged = True
            return
        self._open(dev.index)

    def _device_removed(self, which: int) -> None:
        if self.joystick is None or which != self.instance_id:
            return
        self.sdl.SDL_JoystickClose(self.joystick)
        self.joystick, self.instance_id = None, -1
        self.axes, self.buttons = [], []  # joy_node empties the message: nothing stale is ever sent
        self.publish_soon = False
        self.log(f"joystick {self.name} unplugged: publishing stopped until it is plugged in again")

    def _axis(self, e) -> bool:
        n_axes = self.sdl.SDL_JoystickNumAxes(self.joystick)
        if e.axis >= n_axes:
            return False
        last = self.axes[e.axis]
        self.axes[e.axis] = axis_value(e.value, self.settings.deadzone)
        if last == self.axes[e.axis]:
            return False
        # joy_node's coalescing: the first change arms a publish within the
        # interval; a later change publishes once the interval has passed.
        interval = self.settings.coalesce_interval_ms
        if interval > 0 and not self.publish_soon:
            self.publish_soon, self.publish_soon_time = True, self.clock()
            return False
        if (self.clock() - self.publish_soon_time) * 1000.0 >= interval:
            self.publish_soon = False
            return True
        return False

    def _button(self, e, down: bool) -> bool:
        if e.button >= len(self.buttons):
            return False
        if self.settings.sticky_buttons:
            if down:
                self.buttons[e.button] = 1 - self.buttons[e.button]
            return down
        self.buttons[e.button] = int(down)
        return True

    def _hat(self, e) -> bool:
        start = self.sdl.SDL_JoystickNumAxes(self.joystick) + 2 * e.hat
        if start + 1 >= len(self.axes):
            return False
        x, y = hat_axes(e.value)
        # joy_node writes only the directions that are set, and zeroes both when centred.
        if x or e.value == 0:
            self.axes[start] = x
        if y or e.value == 0:
            self.axes[start + 1] = y
        return True

    def step(self) -> bool:
        """Wait for one event (joy_node's eventThread loop body); True when a
        message is due."""
        sdl2, s = self.sdl, self.settings
        while True:
            try:
                self.commands.get_nowait()()
            except queue.Empty:
                break
        if self.joystick is None and not self._waiting_logged:
            self._device_added()  # devices present before SDL's added events were read
        wait_ms = s.autorepeat_interval_ms
        if self.publish_soon:
            wait_ms = min(wait_ms, s.coalesce_interval_ms)
        publish = False
        if sdl2.SDL_WaitEventTimeout(ctypes.byref(self._event), wait_ms) == 1:
            e, t = self._event, self._event.type
            mine = self.joystick is not None
            if t == sdl2.SDL_JOYAXISMOTION and mine and e.jaxis.which == self.instance_id:
                publish = self._axis(e.jaxis)
            elif t in (sdl2.SDL_JOYBUTTONDOWN, sdl2.SDL_JOYBUTTONUP) and mine and e.jbutton.which == self.instance_id:
                publish = self._button(e.jbutton, t == sdl2.SDL_JOYBUTTONDOWN)
            elif t == sdl2.SDL_JOYHATMOTION and mine and e.jhat.which == self.instance_id:
                publish = self._hat(e.jhat)
            elif t == sdl2.SDL_JOYDEVICEADDED:
                self._device_added()
            elif t == sdl2.SDL_JOYDEVICEREMOVED:
                self._device_removed(e.jdevice.which)
        if not publish:
            now = self.clock()
            if (s.autorepeat_rate > 0 and (now - self.last_publish) * 1000.0 >= s.autorepeat_interval_ms) \
                    or self.publish_soon:
                self.last_publish, publish, self.publish_soon = now, True, False
        return publish and self.joystick is not None

    def close(self) -> None:
        if self.joystick is not None:
            self.sdl.SDL_JoystickClose(self.joystick)
            self.joystick = None
        self.sdl.SDL_QuitSubSystem(self.sdl.SDL_INIT_JOYSTICK)


class VirtualPad:
    """An SDL virtual joystick (SDL_JoystickAttachVirtualEx) in the layout
    of an Xbox pad under Linux: 6 axes (left X, left Y, LT, right X, right Y,
    RT), 11 buttons, 1 hat. Values are raw SDL values (int16); SDL delivers
    them as events through its own joystick code, as for a real device. Must
    be used on the SDL thread (see :meth:`Gamepad.run_later`)."""

    def __init__(self, name: str = "uuvctl virtual pad", axes: int = 6, buttons: int = 11, hats: int = 1):
        self.sdl = init_sdl()
        self.name, self.counts = name, (axes, buttons, hats)
        self._name_buf = name.encode()
        self.joystick = None

    def plug(self) -> None:
        sdl2 = self.sdl
        if self.joystick is not None:
            return
        desc = sdl2.SDL_VirtualJoystickDesc()
        desc.version = sdl2.SDL_VIRTUAL_JOYSTICK_DESC_VERSION
        desc.type = sdl2.SDL_JOYSTICK_TYPE_UNKNOWN  # a raw joystick: SDL leaves every axis at 0
        desc.naxes, desc.nbuttons, desc.nhats = self.counts
        desc.name = self._name_buf
        index = sdl2.SDL_JoystickAttachVirtualEx(ctypes.byref(desc))
        if index < 0:
            raise GamepadError(f"cannot attach a virtual joystick: {sdl2.SDL_GetError().decode(errors='replace')}")
        self.joystick = sdl2.SDL_JoystickOpen(index)

    def unplug(self) -> None:
        sdl2 = self.sdl
        if self.joystick is None:
            return
        instance = sdl2.SDL_JoystickInstanceID(self.joystick)
        for i in range(sdl2.SDL_NumJoysticks()):
            if sdl2.SDL_JoystickGetDeviceInstanceID(i) == instance:
                sdl2.SDL_JoystickDetachVirtual(i)
                break
        sdl2.SDL_JoystickClose(self.joystick)
        self.joystick = None

    def axis(self, i: int, raw: int) -> None:
        if self.joystick is not None:
            self.sdl.SDL_JoystickSetVirtualAxis(self.joystick, i, max(-32768, min(32767, int(raw))))

    def button(self, i: int, pressed: bool) -> None:
        if self.joystick is not None:
            self.sdl.SDL_JoystickSetVirtualButton(self.joystick, i, int(bool(pressed)))

    def hat(self, i: int, value: int) -> None:
        if self.joystick is not None:
            self.sdl.SDL_JoystickSetVirtualHat(self.joystick, i, int(value))

    def command(self, line: str) -> str | None:
        """Apply one text command; None if done, else the reason it was refused.
        ``axis I RAW``, ``button I 0|1``, ``hat I MASK`` (SDL_HAT_* bits:
        up 1, right 2, down 4, left 8), ``unplug``, ``plug``."""
        words = line.split()
        if not words:
            return None
        try:
            if words[0] in ("plug", "unplug") and len(words) == 1:
                getattr(self, words[0])()
            elif words[0] in ("axis", "button", "hat") and len(words) == 3:
                getattr(self, words[0])(int(words[1]), int(words[2]))
            else:
                return f"unknown command {line.strip()!r}"
        except ValueError:
            return f"not integers: {line.strip()!r}"
        return None
