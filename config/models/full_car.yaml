# 7-DOF full car + seat + 4-DOF human (12 DOF): proof that the description is general.
name: full_car
description: full car (bounce, pitch, roll, four wheels) with a driver's seat and the seed's half-car human
include: [parts/full_vehicle.yaml, parts/human_abbas_seed.yaml]
