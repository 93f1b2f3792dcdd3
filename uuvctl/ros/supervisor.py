"""The one process supervisor of ``uuvctl demo``, ``uuvctl fly`` and the
ArduSub SITL demo: uuvctl nodes started as processes of their own, watched,
and stopped in order.

- Each process runs ``python -m uuvctl.cli VERB ... --ros-args ...``, with its
  parameters in ``<logs>/<name>.params.yaml`` and its output in
  ``<logs>/<name>.log``.
- A background process gets a session of its own, so a Ctrl-C in the terminal
  reaches the supervisor only, and the supervisor stops the processes in
  order, not the terminal mid-start. A foreground one (the keyboard) shares
  the terminal.
- :meth:`Supervisor.stop` stops them in the reverse order of their start:
  SIGINT, then the process's stop timeout, then SIGKILL. The pilot goes
  first and the plant last; a bridge started first is stopped last, after
  the controller that fed it.

:func:`run_on_ros` is the ROS part every demo shares: rclpy up, the body,
the clean-up and rclpy down, with one exit code.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import threading
from pathlib import Path

from uuvctl.app.demo import DemoError

STOP_TIMEOUT = 20.0  # s a process gets to exit after SIGINT before it is killed


@dataclasses.dataclass
class Process:
    name: str
    proc: subprocess.Popen
    stop_timeout: float
    stop_note: str | None = None  # said while waiting for it to stop (a long, useful exit)


class Supervisor:
    """uuvctl processes started together and stopped together."""

    def __init__(self, logs: Path, ns: str | None = None, stop_timeout: float = STOP_TIMEOUT, say=print):
        self.logs, self.ns, self.stop_timeout, self.say = logs, ns, stop_timeout, say
        self.processes: list[Process] = []
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, verb_args: list[str], params: dict | None = None, ns: str | None = None,
              ros_args: list[str] = (), foreground: bool = False, stdin=subprocess.DEVNULL,
              stop_timeout: float | None = None, stop_note: str | None = None) -> subprocess.Popen:
        """Start ``uuvctl VERB_ARGS`` as ``name`` in namespace ``ns`` (or the
        supervisor's); ``params`` go in a parameter file."""
        import yaml

        ros = ["--ros-args"]
        if ns or self.ns:
            ros += ["-r", f"__ns:={ns or self.ns}"]
        if params:
            pfile = self.logs / f"{name}.params.yaml"
            pfile.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
            ros += ["--params-file", str(pfile)]
        ros += list(ros_args)
        cmd = [sys.executable, "-m", "uuvctl.cli", *verb_args, *(ros if len(ros) > 1 else ())]
        if foreground:  # this terminal and its process group: the terminal's Ctrl-C reaches it
            proc = subprocess.Popen(cmd)
        else:
            with open(self.logs / f"{name}.log", "w") as log:
                proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=stdin,
                                        start_new_session=True)
        self.processes.append(Process(name, proc, self.stop_timeout if stop_timeout is None else stop_timeout,
                                      stop_note))
        return proc

    def exited(self) -> tuple[str, int] | None:
        """(name, exit code) of the first process that has exited, if any."""
        for p in self.processes:
            if p.proc.poll() is not None:
                return p.name, p.proc.returncode
        return None

    def check(self) -> None:
        """Raise :class:`DemoError` if a process has exited."""
        gone = self.exited()
        if gone is not None:
            raise DemoError(f"the {gone[0]} node exited with code {gone[1]}; see {self.logs}")

    def stop(self) -> None:
        """Each process in the reverse order of its start: SIGINT, its stop
        timeout, then SIGKILL. Safe to call again."""
        for p in reversed(self.processes):
            if p.proc.poll() is None:
                p.proc.send_signal(signal.SIGINT)
                if p.stop_note:
                    self.say(p.stop_note)
            try:
                p.proc.wait(timeout=p.stop_timeout)
            except subprocess.TimeoutExpired:
                print(f"uuvctl: {p.name} did not stop within {p.stop_timeout:g} s; killed", file=sys.stderr)
                p.proc.kill()
                p.proc.wait()


def run_on_ros(body, cleanup, kept=lambda: "") -> tuple[int, object]:
    """A demo's ROS part, for every backend: rclpy up, ``body()``, then
    ``cleanup()`` and rclpy down whatever happens. Returns (0, what body
    returned), or the exit code with its message printed: 1 for a
    DemoError, 130 for Ctrl-C (one line: ``kept()``, what was kept).
    rclpy does not take SIGINT here: a Ctrl-C is a KeyboardInterrupt in
    the demo's own code, not an invalid context in the middle of a call."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    ctrl_c = threading.Event()

    def on_sigint(signum, frame):
        ctrl_c.set()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    interrupted = False
    try:
        return 0, body()
    except DemoError as exc:
        print(f"uuvctl demo: {exc}", file=sys.stderr)
        return 1, None
    except KeyboardInterrupt:
        interrupted = True
        return 130, None
    except Exception:  # noqa: BLE001
        # Raised inside rclpy's C++ (a message being taken), pybind11 turns
        # the KeyboardInterrupt into a RuntimeError: still a Ctrl-C.
        if not ctrl_c.is_set():
            raise
        interrupted = True
        return 130, None
    finally:
        signal.signal(signal.SIGINT, previous)
        try:
            cleanup()
        except KeyboardInterrupt:  # a second Ctrl-C: stop the nodes all the same
            cleanup()
        if rclpy.ok():
            rclpy.shutdown()
        if interrupted:
            print(f"uuvctl demo: interrupted; {kept() or 'nothing was flown yet'}", file=sys.stderr)
