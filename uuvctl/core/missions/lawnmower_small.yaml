# A small survey, the demo's: a 6 m x 4 m area at 1.5 m depth, three lanes
# 2 m apart along north, from the origin, turning to starboard (east) first.
# Small enough for a pool, and for a SITL run of about a minute.
frame: ned
speed: 0.5
acceptance_radius: 0.2
heading: path
end: hold
legs:
  - goto: [0, 0, 1.5]
  - lawnmower: {origin: [0, 0], length: 6, width: 4, spacing: 2, depth: 1.5, yaw: 0}
