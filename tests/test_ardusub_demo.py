"""``uuvctl demo --backend ardusub-sitl`` without a SITL binary: a clear
message and exit code 2, never a traceback. (The demo itself flies what
test_ardusub_closed_loop.py and test_ardusub_mission.py check; it takes
about 130 s, too long for CI.)"""

import subprocess
import sys


def test_missing_sitl_binary_is_a_clear_message(tmp_path):
    out = subprocess.run([sys.executable, "-m", "uuvctl.cli", "demo", "--backend", "ardusub-sitl",
                          "--sitl", str(tmp_path / "no-such-ardusub"), "--out", str(tmp_path / "run")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr + out.stdout
    assert "ArduSub SITL binary not found" in out.stderr and "--sitl" in out.stderr


def test_bad_speedup_is_refused(tmp_path):
    out = subprocess.run([sys.executable, "-m", "uuvctl.cli", "demo", "--backend", "ardusub-sitl",
                          "--speedup", "50"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--speedup" in out.stderr
