"""The pass-through bridge's watchdog: a process of its own that puts the
autopilot's parameters back when the bridge dies without doing so.

    python -m uuvctl.mavlink.watchdog CONNECTION SAVED_PATH LOCK_FD

The bridge starts it with a pipe on its stdin and its lock on the saved
parameters (``LOCK_FD``, inherited). When the pipe closes (the bridge
exited, or was killed with ``kill -9``) and the saved file is still there,
the watchdog opens the link itself (the bridge's socket is free by then)
and restores the saved values, so that pass-through does not outlive the
bridge: a ground station's sticks cannot drive single thrusters of a
disarmed vehicle. It cannot help when the whole companion computer or the
link dies; the guard (output: thrusters) covers that.
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str]) -> int:
    connection, saved_path, lock_fd = argv
    sys.stdin.buffer.read()  # until the bridge's end of the pipe closes
    if not os.path.exists(saved_path):
        return 0  # the bridge restored them itself
    from uuvctl.mavlink.bridge import BridgeSettings, restore

    def say(level: str, text: str) -> None:
        print(f"[uuvctl ardusub watchdog] [{level}] {text}", file=sys.stderr, flush=True)

    say("warn", "the bridge died with pass-through set: restoring the saved parameters")
    settings = BridgeSettings(connection=connection, output="manual_control", saved_params=saved_path)
    ok = restore(settings, say, timeout=30.0, locked=True)
    os.close(int(lock_fd))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
