# terramech node parameters for the BorealTC Husky A200 runs (data/real/borealtc).
# Husky geometry from Clearpath's husky_description (approximate, not stated by the dataset):
# wheelbase 0.512 m, track 0.5708 m, wheel radius 0.1651 m, width 0.1143 m, mass about 50 kg.
# Soil: sandy loam preset (the snow run has no fitting preset; loads and sinkage are illustrative).
# Joint effort in these bags is the motor current [A], not a torque: effort_scale 0 (no torque
# measurement). There is no odometry: slip is unobservable, the node says so and keeps serving loads
# and static sinkage.
#   terramech replay data/real/borealtc/sandy_loam_01 --config data/real/borealtc/params.yaml --out OUT
/**/terramech_node:
  ros__parameters:
    wheels:
      names: [fl, fr, rl, rr]
      joints: [front_left_wheel, front_right_wheel, rear_left_wheel, rear_right_wheel]
      x: [0.256, 0.256, -0.256, -0.256]
      y: [0.2854, -0.2854, 0.2854, -0.2854]
      radius: [0.1651]
      width: [0.1143]
      effort_scale: [0.0]
    vehicle:
      mass_kg: 50.0
      com_z: 0.1
    model:
      soil_preset: seed001_sandy_loam
    topics:
      odom: /odom                               # not in these bags: reported missing
