"""``uuvctl allocate``: wrenches from a CSV file (columns X,Y,Z,K,M,N) to
thrusts and PWM, with what was not given where thrusters have failed."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from uuvctl.app.args import vehicle_arg
from uuvctl.app.thrusters import thruster_options, thruster_setup
from uuvctl.core.allocation import AXES, Allocator
from uuvctl.core.drive import Drive
from uuvctl.model.vehicle import Vehicle


def add_parser(sub) -> None:
    alc = sub.add_parser("allocate", help="allocate wrenches (CSV X,Y,Z,K,M,N) to thrusts and PWM")
    alc.add_argument("--vehicle", default="bluerov2_heavy", help="profile [%(default)s]")
    alc.add_argument("--wrenches", type=Path, required=True, help="input CSV with the columns X,Y,Z,K,M,N")
    alc.add_argument("--out", type=Path, required=True, help="output CSV")
    alc.add_argument("--mode", choices=("direction", "priority"), default="direction",
                     help="beyond the attainable set: keep the direction, or attitude first [%(default)s]")
    thruster_options(alc)
    alc.set_defaults(func=run, parser=alc)


def run(args, parser) -> int:
    vehicle = vehicle_arg(args, parser)
    failed = thruster_setup(args, parser, vehicle)
    try:
        done = allocate_file(vehicle, args.wrenches, args.out, failed, args.mode, args.voltage)
    except ValueError as exc:
        parser.error(str(exc))
    print(f"allocated {done['rows']} wrenches ({done['saturated']} saturated, {done['mode']} mode, "
          f"{done['voltage']:g} V); wrote {args.out}")
    if done["rank"] < 6:
        print(f"rank {done['rank']} of 6 with these thrusters failed: each wrench is given as its least-squares "
              "projection onto what is left; the rX..rN columns hold what is not given")
    return 0


def read_wrenches(path: Path) -> np.ndarray:
    """IN.csv with the columns X,Y,Z,K,M,N (any order, others ignored)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: file not found")
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file (expected a header X,Y,Z,K,M,N)") from None
        missing = [a for a in AXES if a not in header]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)} (need X,Y,Z,K,M,N)")
        cols = [header.index(a) for a in AXES]
        rows = []
        for line, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                values = [float(row[c]) for c in cols]
            except (ValueError, IndexError):
                raise ValueError(f"{path}:{line}: expected numbers in X,Y,Z,K,M,N, got {row!r}") from None
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{path}:{line}: NaN or infinity in {row!r}")
            rows.append(values)
    if not rows:
        raise ValueError(f"{path}: no wrenches (only a header)")
    return np.array(rows)


def allocate_file(vehicle: Vehicle, src: Path, dst: Path, failed=(), mode: str = "direction",
                  voltage: float | None = None) -> dict:
    """Allocate every wrench of src and write dst: the inputs, then t1..tn
    (N), pwm1..pwmn (us), aX..aN (achieved), rX..rN (the residual tau -
    achieved: what is not given) and saturated (0/1)."""
    taus = read_wrenches(src)
    drive = Drive(vehicle, voltage, mode, [k + 1 for k in failed])  # the controller's chain
    volts = drive.voltage
    f, pwm, achieved, saturated = drive.command_many(taus)
    n = f.shape[1]
    header = list(AXES) + [f"t{k}" for k in range(1, n + 1)] + [f"pwm{k}" for k in range(1, n + 1)]
    header += [f"a{a}" for a in AXES] + [f"r{a}" for a in AXES] + ["saturated"]
    residual = Allocator.residual(taus, achieved)
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open(dst, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(len(taus)):
            w.writerow(
                [repr(float(v)) for v in taus[k]] + [f"{v:.6f}" for v in f[k]] + [f"{v:.1f}" for v in pwm[k]]
                + [f"{v:.6f}" for v in achieved[k]] + [f"{v:.6f}" for v in residual[k]] + [int(saturated[k])]
            )
    return {"rows": len(taus), "saturated": int(saturated.sum()), "voltage": volts, "mode": mode,
            "rank": drive.allocator.rank}

