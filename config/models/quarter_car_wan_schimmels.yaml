name: quarter_car_wan_schimmels
description: seed quarter car (Table 1) with seat and the original Wan & Schimmels (1995) human
include: [parts/quarter_vehicle_seed.yaml, parts/human_wan_schimmels_1995.yaml]
