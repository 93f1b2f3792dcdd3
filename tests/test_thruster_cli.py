"""`uuvctl thrusters` and `uuvctl allocate`: output, files and bad input (exit 2)."""

import csv
import json

import numpy as np
import pytest

from uuvctl.cli import main
from uuvctl.model.thruster_model import T200
from uuvctl.model.vehicle import load_vehicle

HEAVY = load_vehicle("bluerov2_heavy")


def test_thrusters_json_has_matrix_limits_and_maxima(capsys):
    assert main(["thrusters", "bluerov2_heavy", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    T = np.array(doc["matrix"])
    assert T.shape == (6, 8)
    # Column 5 (motor 5, front-right vertical at (0.12, 0.218, 0)) pushes down: (0,0,1, y, -x, 0).
    np.testing.assert_allclose(T[:, 4], [0, 0, 1, 0.218, -0.120, 0], atol=1e-12)
    assert doc["rank"] == 6
    s = np.linalg.svd(T, compute_uv=False)
    assert doc["condition_number"] == pytest.approx(s[0] / s[-1])
    np.testing.assert_allclose(doc["limits"], [[-4.07 * 9.80665, 5.25 * 9.80665]] * 8)
    assert set(doc["max_wrench"]) == {"X", "Y", "Z", "K", "M", "N"}
    # Heave by hand: four verticals, all forward (down) or all reverse (up).
    assert doc["max_wrench"]["Z"] == pytest.approx([-4 * 4.07 * 9.80665, 4 * 5.25 * 9.80665])


def test_thrusters_table_failed_voltage_and_plot(capsys, tmp_path):
    png = tmp_path / "att.png"
    assert main(["thrusters", "bluerov2_heavy_vonbenzon", "--failed", "3", "--voltage", "12",
                 "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "rank 6" in out and "thrusters 3 failed" in out and "intact" in out
    assert "12 V" in out and "[ -28.64,   36.38]" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def write_wrenches(path, rows, header="X,Y,Z,K,M,N"):
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")


def test_allocate_writes_thrusts_pwm_achieved_and_flag(tmp_path, capsys):
    src, dst = tmp_path / "in.csv", tmp_path / "out.csv"
    rows = [[10, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 80], [0, 0, -50, 5, 0, 0]]
    write_wrenches(src, rows)
    assert main(["allocate", "--vehicle", "bluerov2_heavy", "--wrenches", str(src), "--out", str(dst),
                 "--failed", "3,7", "--mode", "priority", "--voltage", "16"]) == 0
    assert "1 saturated" in capsys.readouterr().out
    with open(dst) as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == (["X", "Y", "Z", "K", "M", "N"] + [f"t{k}" for k in range(1, 9)]
                              + [f"pwm{k}" for k in range(1, 9)] + ["aX", "aY", "aZ", "aK", "aM", "aN"]
                              + ["rX", "rY", "rZ", "rK", "rM", "rN", "saturated"])
    model = T200()
    for row, tau in zip(table, rows):
        f = np.array([float(row[f"t{k}"]) for k in range(1, 9)])
        assert f[2] == 0 and f[6] == 0  # motors 3 and 7 failed
        a = np.array([float(row[f"a{x}"]) for x in "XYZKMN"])
        np.testing.assert_allclose(HEAVY.T @ f, a, atol=1e-4)  # achieved = T f (6 decimals written)
        r = np.array([float(row[f"r{x}"]) for x in "XYZKMN"])
        np.testing.assert_allclose(r, np.array(tau, float) - a, atol=1e-5)  # the residual: what is not given
        pwm = np.array([float(row[f"pwm{k}"]) for k in range(1, 9)])
        np.testing.assert_allclose(model.pwm_to_thrust(pwm, 16), f, atol=0.05)  # PWM written to 0.1 us
        assert pwm[2] == 1500 and pwm[6] == 1500
    assert [int(r["saturated"]) for r in table] == [0, 1, 0]
    np.testing.assert_allclose([float(table[0][f"a{x}"]) for x in "XYZKMN"], rows[0], atol=1e-5)


@pytest.mark.parametrize(
    "content, extra, message",
    [
        ("X,Y,Z,K,M\n1,2,3,4,5\n", [], "missing column"),
        ("X,Y,Z,K,M,N\n1,2,x,4,5,6\n", [], "expected numbers"),
        ("X,Y,Z,K,M,N\n1,2,nan,4,5,6\n", [], "NaN"),
        ("X,Y,Z,K,M,N\n", [], "no wrenches"),
        ("", [], "empty file"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--failed", "9"], "motor numbers 1..8"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--failed", "a"], "motor numbers"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--failed", "1,2,3,4,5,6,7,8"], "every thruster"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--failed", "3,3"], "listed twice"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--voltage", "30"], "10-20 V"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--mode", "clip"], "invalid choice"),
        ("X,Y,Z,K,M,N\n1,2,3,4,5,6\n", ["--vehicle", "nope"], "unknown vehicle"),
    ],
)
def test_allocate_bad_input_exits_2_and_writes_nothing(content, extra, message, tmp_path, capsys):
    src, dst = tmp_path / "in.csv", tmp_path / "out.csv"
    src.write_text(content)
    args = ["allocate", "--wrenches", str(src), "--out", str(dst)] + extra
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert not dst.exists()


def test_allocate_missing_file_and_profile_without_thrusters(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["allocate", "--wrenches", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o.csv")])
    assert info.value.code == 2 and "not found" in capsys.readouterr().err
    data = HEAVY.to_dict()
    for key in ("thrusters", "thruster_model", "thruster_voltage"):
        data.pop(key)
    import yaml

    bare = tmp_path / "bare.yaml"
    bare.write_text(yaml.safe_dump(data))
    with pytest.raises(SystemExit) as info:
        main(["thrusters", str(bare)])
    assert info.value.code == 2 and "no thrusters" in capsys.readouterr().err


def test_with_the_verticals_failed_rank_3_the_lost_directions_and_the_projection(tmp_path, capsys):
    """--failed 5,6,7,8: the four horizontals are left, each column with
    K = -h Y and M = h X (h their lever arm in z) and Z = 0, so rank 3. The
    report says so, with a basis of the lost directions checked against the
    matrix itself; allocate gives the least-squares projection of tau onto
    the range of what is left (computed here with numpy's lstsq), scaled
    into the limits, and the residual."""
    import json

    assert main(["thrusters", "bluerov2_heavy", "--failed", "5,6,7,8"]) == 0
    limits = [ln for ln in capsys.readouterr().out.splitlines() if " channel " in ln]
    assert [ln.split()[0] for ln in limits if "FAILED" in ln] == ["5", "6", "7", "8"] and len(limits) == 8
    assert main(["thrusters", "bluerov2_heavy", "--failed", "5,6,7,8", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    Ta = HEAVY.T[:, :4]
    assert doc["rank"] == 3 == np.linalg.matrix_rank(Ta) and doc["rank_intact"] == 6
    lost = np.array(doc["lost_directions"])
    assert lost.shape == (3, 6)
    np.testing.assert_allclose(lost @ lost.T, np.eye(3), atol=1e-9)  # orthonormal
    np.testing.assert_allclose(lost @ Ta, 0.0, atol=1e-9)  # orthogonal to every remaining column
    h = Ta[3, 0] / -Ta[1, 0]  # K = -h Y
    np.testing.assert_allclose(Ta[3], -h * Ta[1], atol=1e-9)
    np.testing.assert_allclose(Ta[4], h * Ta[0], atol=1e-9)
    assert main(["thrusters", "bluerov2_heavy", "--failed", "5,6,7,8"]) == 0
    assert "rank 3 of 6" in capsys.readouterr().out

    src, dst = tmp_path / "in.csv", tmp_path / "out.csv"
    rows = [[10, 0, 0, 0, 0, 0], [1000, 1000, 1000, 100, 100, 100]]
    write_wrenches(src, rows)
    assert main(["allocate", "--vehicle", "bluerov2_heavy", "--wrenches", str(src), "--out", str(dst),
                 "--failed", "5,6,7,8"]) == 0
    assert "rank 3 of 6" in capsys.readouterr().out
    with open(dst) as fh:
        table = list(csv.DictReader(fh))
    for row, tau in zip(table, rows):
        tau = np.array(tau, float)
        proj = Ta @ np.linalg.lstsq(Ta, tau, rcond=None)[0]  # the least-squares projection onto range(Ta)
        a = np.array([float(row[f"a{x}"]) for x in "XYZKMN"])
        cos = a @ proj / np.linalg.norm(a) / np.linalg.norm(proj)
        assert cos > 1 - 1e-9 and np.linalg.norm(a) <= np.linalg.norm(proj) + 1e-6, (a, proj)
        r = np.array([float(row[f"r{x}"]) for x in "XYZKMN"])
        np.testing.assert_allclose(r, tau - a, atol=1e-5)
    a0 = np.array([float(table[0][f"a{x}"]) for x in "XYZKMN"])
    assert a0[4] > 0.5  # a pure surge gives pitch too: M = h X, physically right
