# The path following of thesis 4.2 as a mission: dive to 0.4 m, then surge
# 10 m north, heading fixed north. Positions in NED (m); depth positive down.
frame: ned
speed: 0.5
acceptance_radius: 0.1
heading: 0
end: hold
legs:
  - goto: {position: [0, 0, 0.4], speed: 0.1, hold: 2}
  - goto: [10, 0, 0.4]
