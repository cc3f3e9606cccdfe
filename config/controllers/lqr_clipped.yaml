# Clipped LQR ("clipped optimal"): the shipped LQR's force law, clipped to what a semi-active
# damper gives (ride_controller.semi_active). Same weights as lqr.yaml. Needs a semi-active
# suspension actuator, e.g. --set actuators.suspension.semi_active=cdc
name: lqr_clipped
description: LQR force law clipped to the semi-active dampers
type: lqr
semi_active: true
weights:
  body_acceleration: 1.0          # [A] as lqr.yaml
  body_pitch_acceleration: 0.5    # [A] as lqr.yaml
  suspension_travel: 1100.0       # [A] as lqr.yaml: 1 / (30 mm)^2
  tyre_deflection: 7000.0         # [A] as lqr.yaml: 1 / (12 mm)^2
force_weight: 1.0e-07             # [A] as lqr.yaml
