# Semi-active skyhook (Karnopp, Crosby & Harwood, ASME J. Eng. Ind. 96 (1974) 619-626): the
# skyhook law F = -c_sky v_body clipped to what a semi-active damper gives, F = -c v with
# c_min <= c <= c_max (ride_controller.semi_active): c = c_sky v_body / v when v_body v > 0,
# else c_min. Needs a model whose suspension actuator is a semi-active damper, e.g.
#   --set actuators.suspension.semi_active=cdc
name: skyhook_semi_active
description: semi-active skyhook on the suspension dampers
type: skyhook
semi_active: true
# [A] the shipped skyhook's value, for a like-for-like comparison: 0.53x the body's critical
# damping 2 sqrt(15 000 x 375) = 4743 N s/m
damping_n_s_m: 2500.0
