"""Missions without ROS: a YAML file of legs and patterns, checked field by
field, expanded into the waypoints a vehicle flies.

A mission (every length in m, speed in m/s, angle in degrees, time in s)::

    frame: ned            # ned (north, east, down) or enu (east, north, up)
    speed: 0.5            # each leg's speed unless it gives its own
    acceptance_radius: 0.3
    heading: path         # path (along each leg) or a fixed yaw in degrees
    end: hold             # hold (the last pose) or surface
    legs:
      - goto: [10, 0, 2]                  # optional: speed, hold, heading
      - lawnmower: {origin: [0, 0], length: 20, width: 10, spacing: 2, depth: 2, yaw: 0}
      - circle: {center: [5, 5], radius: 3, depth: 2, turns: 1, direction: cw}
      - spiral: {center: [5, 5], radius: 3, depth: [1, 3], turns: 2, direction: ccw}
      - poses: [{t: 0, position: [0, 0, 1], yaw: 0}, {t: 20, position: [5, 0, 1], yaw: 90}]

A lawnmower runs its lanes along ``yaw`` (0: north), ``spacing`` apart
across a ``length`` x ``width`` area from its ``origin`` corner, turning to
starboard first. A circle or spiral is an arc about its centre (``cw``:
clockwise seen from above), cut into waypoints :data:`ARC_STEP` degrees
apart at most, for the status and the metrics, and flown as one arc: each of those
waypoints carries the centre and the angle swept on the way to it
(:func:`on_leg`).
Positions, origins, centres and yaws are in the mission's frame (ENU: x
east, y north, z up, yaw from east counter-clockwise); a pattern's
``depth`` is a depth (down) in either. :func:`load_mission` gives the
waypoints in NED.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml

FRAMES = ("ned", "enu")
ENDS = ("hold", "surface")
PATTERNS = ("goto", "lawnmower", "circle", "spiral", "poses")
ARC_STEP = 10.0  # deg of arc between two waypoints of a circle or spiral
MAX_EXTENT = 1e4  # m: farther is a typo, not a mission
MAX_SPEED = 5.0  # m/s
MAX_WAYPOINTS = 100_000


class MissionError(ValueError):
    """A mission file that cannot be flown: the field and the reason."""


@dataclasses.dataclass(frozen=True)
class Waypoint:
    position: tuple  # m, NED
    speed: float  # m/s on the way here
    yaw: float | None  # rad (NED: from north, to east); None: along the path
    hold: float = 0.0  # s to stay once there
    leg: int = 0  # which leg of the file it comes from
    time: float | None = None  # s from the mission's start, for a pose with a time
    arc: tuple | None = None  # (north, east, sweep rad): the way here is an arc about that centre; None: straight


@dataclasses.dataclass(frozen=True)
class Mission:
    frame: str
    speed: float
    acceptance_radius: float
    end: str
    waypoints: tuple  # of Waypoint, NED


def _number(value, where: str, low: float = -math.inf, high: float = math.inf, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissionError(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if positive and value <= 0:
        raise MissionError(f"{where}: must be positive, got {value:g}")
    if not low <= value <= high:
        raise MissionError(f"{where}: must be within {low:g}..{high:g}, got {value:g}")
    return value


def _vector(value, n: int, where: str) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise MissionError(f"{where}: must be a list of {n} numbers, got {value!r}")
    return tuple(_number(v, f"{where}[{i}]", -MAX_EXTENT, MAX_EXTENT) for i, v in enumerate(value))


def _fields(doc, where: str, required: tuple, optional: tuple) -> dict:
    if not isinstance(doc, dict):
        raise MissionError(f"{where}: must be a mapping, got {doc!r}")
    unknown = sorted(set(doc) - set(required) - set(optional))
    if unknown:
        raise MissionError(f"{where}: unknown field {unknown[0]!r} (fields: {', '.join(required + optional)})")
    missing = [k for k in required if k not in doc]
    if missing:
        raise MissionError(f"{where}: missing field {missing[0]!r}")
    return doc


def _heading(value, where: str) -> float | None:
    """None for 'path', else a yaw in rad."""
    if value == "path":
        return None
    return math.radians(_number(value, where, -360.0, 360.0))


def _to_ned(p, frame: str) -> tuple:
    """A position of the mission's frame in NED (ENU: east, north, up)."""
    return (p[1], p[0], -p[2]) if frame == "enu" else tuple(p)


def _horizontal_to_ned(p, frame: str) -> tuple:
    """A horizontal point (x, y) of the mission's frame as (north, east)."""
    return (p[1], p[0]) if frame == "enu" else tuple(p)


def _yaw_to_ned(yaw: float | None, frame: str) -> float | None:
    """A yaw of the mission's frame (ENU: from east, counter-clockwise) in NED."""
    if yaw is None or frame == "ned":
        return yaw
    return math.pi / 2 - yaw


def _arc(center, radius: float, depths: tuple, turns: float, direction: str) -> list:
    """(point, arc) of a circle (constant depth) or spiral (depth from first
    to last), NED: angle from north, clockwise seen from above for 'cw'.
    The first point is reached straight (arc None), each other one by an
    arc about ``center`` (``arc``: the centre and the signed angle swept)."""
    n = max(1, int(math.ceil(turns * 360.0 / ARC_STEP)))
    sign = 1.0 if direction == "cw" else -1.0
    sweep = sign * math.radians(turns * 360.0) / n
    points = []
    for k in range(n + 1):
        angle = sweep * k
        depth = depths[0] + (depths[1] - depths[0]) * k / n
        points.append(((center[0] + radius * math.cos(angle), center[1] + radius * math.sin(angle), depth),
                       None if k == 0 else (float(center[0]), float(center[1]), sweep)))
    return points


def _lawnmower(origin, length: float, width: float, spacing: float, depth: float, yaw: float) -> list:
    """The lanes' ends: along ``yaw`` for ``length``, stepping ``spacing``
    to starboard each lane, until ``width`` is covered."""
    lanes = int(math.floor(width / spacing + 1e-9)) + 1
    along = (math.cos(yaw), math.sin(yaw))
    across = (-math.sin(yaw), math.cos(yaw))  # starboard of the lanes' direction (NED: z down)
    points = []
    for i in range(lanes):
        ends = (0.0, length) if i % 2 == 0 else (length, 0.0)
        for s in ends:
            points.append((origin[0] + s * along[0] + i * spacing * across[0],
                           origin[1] + s * along[1] + i * spacing * across[1], depth))
    return points


def parse_mission(doc) -> Mission:
    """A checked :class:`Mission` from a parsed YAML document; raises
    :class:`MissionError` naming the field and the reason."""
    doc = _fields(doc, "mission", ("legs",), ("frame", "speed", "acceptance_radius", "heading", "end"))
    frame = doc.get("frame", "ned")
    if frame not in FRAMES:
        raise MissionError(f"frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
    speed = _number(doc.get("speed", 0.5), "speed", 0.0, MAX_SPEED, positive=True)
    radius = _number(doc.get("acceptance_radius", 0.3), "acceptance_radius", 0.0, 100.0, positive=True)
    heading = _heading(doc.get("heading", "path"), "heading")
    end = doc.get("end", "hold")
    if end not in ENDS:
        raise MissionError(f"end: must be one of {', '.join(ENDS)}, got {end!r}")
    legs = doc["legs"]
    if not isinstance(legs, list) or not legs:
        raise MissionError("legs: must be a non-empty list of legs")
    waypoints: list[Waypoint] = []
    for k, leg in enumerate(legs):
        where = f"legs[{k}]"
        if not isinstance(leg, dict) or len(leg) != 1 or next(iter(leg)) not in PATTERNS:
            raise MissionError(f"{where}: must be one of {', '.join(PATTERNS)} (a mapping with one key), "
                               f"got {leg!r}")
        kind, body = next(iter(leg.items()))
        where = f"{where}.{kind}"
        if kind == "goto":
            if isinstance(body, list):
                body = {"position": body}
            body = _fields(body, where, ("position",), ("speed", "hold", "heading"))
            p = _vector(body["position"], 3, f"{where}.position")
            waypoints.append(Waypoint(_to_ned(p, frame),
                                      _number(body.get("speed", speed), f"{where}.speed", 0.0, MAX_SPEED, True),
                                      _yaw_to_ned(_heading(body.get("heading", "path"), f"{where}.heading")
                                                  if "heading" in body else heading, frame),
                                      _number(body.get("hold", 0.0), f"{where}.hold", 0.0, 1e5), k))
            continue
        if kind == "poses":
            if not isinstance(body, list) or not body:
                raise MissionError(f"{where}: must be a non-empty list of poses")
            last_t = -math.inf
            for i, pose in enumerate(body):
                w = f"{where}[{i}]"
                pose = _fields(pose, w, ("t", "position"), ("yaw",))
                t = _number(pose["t"], f"{w}.t", 0.0, 1e6)
                if t <= last_t:
                    raise MissionError(f"{w}.t: the times must increase, got {t:g} after {last_t:g}")
                last_t = t
                yaw = _heading(pose.get("yaw", "path"), f"{w}.yaw") if "yaw" in pose else heading
                waypoints.append(Waypoint(_to_ned(_vector(pose["position"], 3, f"{w}.position"), frame), speed,
                                          _yaw_to_ned(yaw, frame), 0.0, k, t))
            continue
        if kind == "lawnmower":
            body = _fields(body, where, ("origin", "length", "width", "spacing", "depth"), ("yaw", "speed"))
            spacing = _number(body["spacing"], f"{where}.spacing", 0.0, MAX_EXTENT, positive=True)
            width = _number(body["width"], f"{where}.width", 0.0, MAX_EXTENT)
            if width / spacing > 10_000:
                raise MissionError(f"{where}.spacing: {spacing:g} m lanes over {width:g} m are too many")
            yaw = math.radians(_number(body.get("yaw", 0.0), f"{where}.yaw", -360.0, 360.0))
            lanes = _lawnmower(_horizontal_to_ned(_vector(body["origin"], 2, f"{where}.origin"), frame),
                               _number(body["length"], f"{where}.length", 0.0, MAX_EXTENT, positive=True),
                               width, spacing, _number(body["depth"], f"{where}.depth", -MAX_EXTENT, MAX_EXTENT),
                               _yaw_to_ned(yaw, frame))
            points = [(p, None) for p in lanes]  # straight lanes
        else:  # circle, spiral
            body = _fields(body, where, ("center", "radius", "depth"), ("turns", "direction", "speed"))
            depth = body["depth"]
            if kind == "spiral":
                depths = _vector(depth, 2, f"{where}.depth")
            else:
                depths = (_number(depth, f"{where}.depth", -MAX_EXTENT, MAX_EXTENT),) * 2
            direction = body.get("direction", "cw")
            if direction not in ("cw", "ccw"):
                raise MissionError(f"{where}.direction: must be cw or ccw, got {direction!r}")
            points = _arc(_horizontal_to_ned(_vector(body["center"], 2, f"{where}.center"), frame),
                          _number(body["radius"], f"{where}.radius", 0.0, MAX_EXTENT, positive=True), depths,
                          _number(body.get("turns", 1.0), f"{where}.turns", 0.0, 100.0, positive=True), direction)
        leg_speed = _number(body.get("speed", speed), f"{where}.speed", 0.0, MAX_SPEED, positive=True)
        waypoints += [Waypoint(p, leg_speed, _yaw_to_ned(heading, frame), 0.0, k, arc=arc)
                      for p, arc in points]  # NED already
        if len(waypoints) > MAX_WAYPOINTS:
            raise MissionError(f"{where}: more than {MAX_WAYPOINTS} waypoints")
    return Mission(frame, speed, radius, end, tuple(waypoints))


def load_mission(path) -> Mission:
    """A mission file, checked; MissionError (with the file's name) otherwise."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise MissionError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise MissionError(f"{path}: not YAML ({exc})") from None
    try:
        return parse_mission(doc)
    except MissionError as exc:
        raise MissionError(f"{path}: {exc}") from None


def nearest_on_segment(x, a, b) -> np.ndarray:
    """The point of segment [a, b] nearest to x (3, or k x 3 points)."""
    x, a, b = (np.asarray(v, dtype=float) for v in (x, a, b))
    d = b - a
    length2 = float(d @ d)
    s = np.zeros(x.shape[:-1]) if length2 == 0.0 else np.clip((x - a) @ d / length2, 0.0, 1.0)
    return a + np.asarray(s)[..., None] * d


def _arc_of(a, w):
    """(centre (2,), radius, start angle, sweep, start depth, depth change,
    length) of the arc from ``a`` to waypoint ``w``."""
    cn, ce, sweep = w.arc
    a = np.asarray(a, dtype=float)
    radius = math.hypot(a[0] - cn, a[1] - ce)
    dz = float(w.position[2] - a[2])
    return (np.array([cn, ce]), radius, math.atan2(a[1] - ce, a[0] - cn), sweep, float(a[2]), dz,
            math.hypot(radius * sweep, dz))


def arc_radius(a, w) -> float:
    """The horizontal radius of the arc from ``a`` to waypoint ``w`` (m)."""
    return _arc_of(a, w)[1]


def leg_length(a, w) -> float:
    """The length of the way from ``a`` to waypoint ``w`` (m): straight, or
    along its arc (a helix where the depth changes)."""
    if w.arc is None:
        return float(np.linalg.norm(np.subtract(w.position, a)))
    return _arc_of(a, w)[-1]


def on_leg(a, w, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point ``s`` m along the way from ``a`` to waypoint ``w``, the
    unit tangent there, and the curvature vector dt/ds (zero on a straight
    leg; -r/R^2 horizontally on an arc of radius R, r from the centre)."""
    a = np.asarray(a, dtype=float)
    if w.arc is None:
        d = np.subtract(w.position, a)
        n = float(np.linalg.norm(d))
        t = d / n if n > 0 else np.zeros(3)
        return a + t * min(max(s, 0.0), n), t, np.zeros(3)
    c, radius, theta0, sweep, z0, dz, length = _arc_of(a, w)
    u = min(max(s, 0.0), length) / length if length > 0 else 0.0
    theta, rate = theta0 + sweep * u, (sweep / length if length > 0 else 0.0)  # d theta / ds
    cos, sin = math.cos(theta), math.sin(theta)
    p = np.array([c[0] + radius * cos, c[1] + radius * sin, z0 + dz * u])
    t = np.array([-radius * sin * rate, radius * cos * rate, dz / length if length > 0 else 0.0])
    k = np.array([-radius * cos * rate * rate, -radius * sin * rate * rate, 0.0])
    return p, t, k


def nearest_on_leg(x, a, w) -> tuple[np.ndarray, np.ndarray]:
    """For points ``x`` (3, or k x 3): the nearest point of the way from
    ``a`` to waypoint ``w`` and how far along it that is (m). On an arc the
    point is at x's angle about the centre (the nearest horizontally), on
    the arc's circle (or helix) within half a turn of the arc's middle: a
    vehicle a little behind or ahead of its piece of a circle is on the
    circle, not off it."""
    x = np.asarray(x, dtype=float)
    if w.arc is None:
        near = nearest_on_segment(x, a, w.position)
        d = np.subtract(w.position, a)
        n = float(np.linalg.norm(d))
        return near, (near - np.asarray(a, dtype=float)) @ (d / n) if n > 0 else np.zeros(x.shape[:-1])
    c, radius, theta0, sweep, z0, dz, length = _arc_of(a, w)
    phi = np.arctan2(x[..., 1] - c[1], x[..., 0] - c[0])
    mid = theta0 + 0.5 * sweep
    off = np.angle(np.exp(1j * (phi - mid)))  # (-pi, pi] about the arc's middle
    u = 0.5 + off / sweep if sweep != 0 else np.zeros_like(off)
    theta = theta0 + sweep * u
    near = np.stack([c[0] + radius * np.cos(theta), c[1] + radius * np.sin(theta), z0 + dz * u], axis=-1)
    return near, u * length


def path_points(mission: Mission, start) -> np.ndarray:
    """The planned path, NED: the start, then every waypoint (k + 1 x 3)."""
    return np.array([tuple(start)] + [w.position for w in mission.waypoints], dtype=float)


def moved(mission: Mission, origin) -> Mission:
    """``mission`` about another point: every waypoint moved by ``origin``
    (NED, m), so that a survey written about its own (0, 0, 0) is flown
    about, say, where the vehicle is."""
    try:
        o = np.asarray(origin, dtype=float)
    except (TypeError, ValueError):
        o = np.full(1, np.nan)
    if o.shape != (3,) or not np.all(np.isfinite(o)) or np.abs(o).max() > MAX_EXTENT:
        raise MissionError(f"origin: must be 3 finite numbers within +-{MAX_EXTENT:g} m, got "
                           f"{o.tolist() if o.shape == (3,) else origin!r}")
    return dataclasses.replace(mission, waypoints=tuple(
        dataclasses.replace(w, position=tuple(float(p) for p in np.add(w.position, o)),
                            arc=None if w.arc is None else (w.arc[0] + float(o[0]), w.arc[1] + float(o[1]), w.arc[2]))
        for w in mission.waypoints))
