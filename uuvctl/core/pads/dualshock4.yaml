# Sony DualShock 4 and DualSense under the Linux `joy` driver (hid-sony /
# hid-playstation). Axes: 0 left X (left = +1), 1 left Y (up = +1),
# 2 L2 (1 released, -1 pressed), 3 right X, 4 right Y, 5 R2, 6-7 d-pad.
# Buttons: 0 cross, 1 circle, 2 triangle, 3 square, 4 L1, 5 R1, 6 L2, 7 R2,
# 8 share/create, 9 options, 10 PS, 11 L3, 12 R3.
# Same functions as the Xbox layout: cross = A, circle = B, options = Start,
# share = Back.
name: dualshock4
dofs:
  surge: [{axis: 1, scale: 1.0}]
  sway: [{axis: 0, scale: -1.0}]
  heave: [{axis: 5, scale: -0.5}, {axis: 2, scale: 0.5}]  # (R2 - L2)/2
  roll: [{button: 5, scale: 1.0}, {button: 4, scale: -1.0}]  # R1 - L1
  pitch: [{axis: 4, scale: 1.0}]
  yaw: [{axis: 3, scale: -1.0}]
# Trigger axes rest at +1.0, but the joy driver reports 0.0 until a trigger is
# first touched; until then uuvctl treats it as released, so one touched
# trigger never reads as half a heave command.
triggers: [2, 5]        # L2, R2: rest at +1.0
buttons:
  reset_attitude: 0    # cross
  log_interval: 1      # circle
  arm: [9, 8]          # options + share
  gain_up: 2           # triangle: joystick gain +10 %
  gain_down: 3         # square: joystick gain -10 %
