# terramech node parameters for the WVU Pathfinder recording s5t1 (data/real/wvu_pathfinder).
# Geometry from the upstream code: wheel radius 0.11 m, track 0.685 m. NOT given upstream (assumed,
# they only affect the loads and the sinkage, not the slip): wheelbase 0.5 m, wheel width 0.1 m,
# mass 30 kg, centre of mass at the centre; soil unknown (sandy loam preset of seed 001).
# The recorded left-wheel velocities are negative when rolling forward: velocity_scale -1 for them.
# Odometry (/odom) is GPS-derived (see SOURCE.md); its speed noise at standstill is ~0.1 m/s, hence
# the standstill threshold of 0.15 m/s.
#   terramech replay data/real/wvu_pathfinder/s5t1 --config data/real/wvu_pathfinder/params.yaml --out OUT
/**/terramech_node:
  ros__parameters:
    wheels:
      names: [fl, fr, rl, rr]
      joints: [front_left_wheel_joint, front_right_wheel_joint, rear_left_wheel_joint, rear_right_wheel_joint]
      x: [0.25, 0.25, -0.25, -0.25]
      y: [0.3425, -0.3425, 0.3425, -0.3425]
      radius: [0.11]
      width: [0.1]
      velocity_scale: [-1.0, 1.0, -1.0, 1.0]
      effort_scale: [0.0]                       # no torque in the recording
    vehicle:
      mass_kg: 30.0
      com_z: 0.1
    model:
      soil_preset: seed001_sandy_loam
    kinematics:
      speed_eps_mps: 0.15
    alignment:
      max_odom_age_s: 0.5                       # 10 Hz GPS with gaps up to 0.3 s
