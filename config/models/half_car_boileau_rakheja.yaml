name: half_car_boileau_rakheja
description: seed half car (Table 2) with seat and the Boileau & Rakheja (1998) human
include: [parts/half_vehicle_seed.yaml, parts/human_boileau_rakheja_1998.yaml]
