# The controller on a mission (ros2 launch uuvctl mission.launch.py), read after
# config/controller.yaml: the path-following gains of thesis 4.2 (Kx = 20 N/m, c = 20 N m,
# Kd = 20 on the linear DOFs and 5 on the angular ones). The launch itself sets full position
# control following the guidance node's reference. Give your own with params_file:=FILE.
/**:
  ros__parameters:
    gains.position: 20.0
    gains.attitude: 20.0
    gains.damping: [20.0, 20.0, 20.0, 5.0, 5.0, 5.0]
