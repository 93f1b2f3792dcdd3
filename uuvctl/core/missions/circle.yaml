# One turn of a 5 m circle at 2 m depth around (5, 0), clockwise seen from
# above, facing along the path.
frame: ned
speed: 0.4
acceptance_radius: 0.3
heading: path
end: hold
legs:
  - goto: [10, 0, 2]
  - circle: {center: [5, 0], radius: 5, depth: 2, turns: 1, direction: cw}
