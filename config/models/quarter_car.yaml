# Quarter car + seat + 4-DOF human of the seed (Table 1): 7 DOF.
name: quarter_car
description: seed quarter car (Table 1) with seat and the Papalukopoulos & Natsiavas human
include: [parts/quarter_vehicle_seed.yaml, parts/human_papalukopoulos_2007.yaml]
