name: half_car_wan_schimmels
description: seed half car (Table 2) with seat and the original Wan & Schimmels (1995) human
include: [parts/half_vehicle_seed.yaml, parts/human_wan_schimmels_1995.yaml]
