# Semi-active groundhook: the groundhook law F = +c_gnd v_wheel clipped to what a semi-active
# damper gives (ride_controller.semi_active). Needs a semi-active suspension actuator, e.g.
#   --set actuators.suspension.semi_active=cdc
name: groundhook_semi_active
description: semi-active groundhook on the suspension dampers
type: groundhook
semi_active: true
damping_n_s_m: 1000.0     # [A] the shipped groundhook's value
