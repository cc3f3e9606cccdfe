# Groundhook damping: a damper from the wheel to the ground, F = +c_gnd * v_wheel (the actuator
# pushes the wheel down when F > 0, so this is -c_gnd v_wheel on the wheel). Improves tyre load
# (road holding) at the expense of body motion. Reference controller, not from the seed.
name: groundhook
description: groundhook damping on the suspension actuators
type: groundhook
damping_n_s_m: 1000.0     # [A]
