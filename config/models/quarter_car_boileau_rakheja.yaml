name: quarter_car_boileau_rakheja
description: seed quarter car (Table 1) with seat and the Boileau & Rakheja (1998) human
include: [parts/quarter_vehicle_seed.yaml, parts/human_boileau_rakheja_1998.yaml]
