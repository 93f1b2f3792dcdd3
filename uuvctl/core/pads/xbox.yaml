# Xbox 360 / One pad under the Linux `joy` driver (ros-drivers joy_node, xpad).
# Layout of thesis fig. 3.2. Axes: 0 left X (left = +1), 1 left Y (up = +1),
# 2 LT (1 released, -1 pressed), 3 right X, 4 right Y, 5 RT, 6-7 d-pad.
# Buttons: 0 A, 1 B, 2 X, 3 Y, 4 LB, 5 RB, 6 Back, 7 Start, 8 Guide, 9 LS, 10 RS.
#
# Each DOF (body FRD: surge forward, sway right, heave down, roll starboard
# down, pitch nose up, yaw clockwise from above) is a sum of terms
# scale * axis value or scale * button (0/1).
name: xbox
dofs:
  surge: [{axis: 1, scale: 1.0}]                        # left stick up = forward
  sway: [{axis: 0, scale: -1.0}]                        # left stick right = starboard
  heave: [{axis: 5, scale: -0.5}, {axis: 2, scale: 0.5}]  # (RT - LT)/2: RT dives
  roll: [{button: 5, scale: 1.0}, {button: 4, scale: -1.0}]  # RB - LB
  pitch: [{axis: 4, scale: 1.0}]                        # right stick up = nose up
  yaw: [{axis: 3, scale: -1.0}]                         # right stick right = turn right
# Trigger axes rest at +1.0, but the joy driver reports 0.0 until a trigger is
# first touched; until then uuvctl treats it as released, so one touched
# trigger never reads as half a heave command.
triggers: [2, 5]        # LT, RT: rest at +1.0
buttons:
  reset_attitude: 0    # A
  log_interval: 1      # B
  arm: [7, 6]          # Start + Back, pressed together
  gain_up: 3           # Y: joystick gain +10 %
  gain_down: 2         # X: joystick gain -10 %
