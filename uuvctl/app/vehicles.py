"""``uuvctl vehicles``: the shipped vehicle profiles."""

from __future__ import annotations


def add_parser(sub) -> None:
    veh = sub.add_parser("vehicles", help="list the shipped vehicle profiles")
    veh.set_defaults(func=run, parser=veh)


def run(args, parser) -> int:
    from uuvctl.model.vehicle import load_vehicle, profile_names

    for name in profile_names():
        v = load_vehicle(name)
        print(f"{name:28s} m = {v.m:g} kg, W = {v.W:.2f} N, B = {v.B:.2f} N")
    return 0

