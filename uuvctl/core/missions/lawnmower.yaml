# A survey: a 20 m x 10 m area at 2 m depth, lanes 2 m apart along north,
# starting at the origin and turning to starboard (east) first.
frame: ned
speed: 0.5
acceptance_radius: 0.1
heading: path
end: hold
legs:
  - goto: [0, 0, 2]
  - lawnmower: {origin: [0, 0], length: 20, width: 10, spacing: 2, depth: 2, yaw: 0}
