# terramech node parameters for the PIAP GRANITE four-wheeled robot of seed 001
# (Table 2: L = 0.425 m, W = 0.59 m, r = 0.0965 m, b = 2 x 0.064 m, m0 = 36.54 kg, m_i = 1.64 kg,
#  x_CM = -0.012 m, z_CM = 0.06 m), on seed 001's dry sand (Table 3).
# Start:   terramech_node --ros-args --params-file config/granite.yaml
# Replay:  terramech replay BAG --config config/granite.yaml --out DIR
# Every parameter is described in config/template.yaml.
/**/terramech_node:
  ros__parameters:
    use_sim_time: false
    wheels:
      names: [fl, fr, rl, rr]
      joints: [front_left_wheel_joint, front_right_wheel_joint, rear_left_wheel_joint, rear_right_wheel_joint]
      x: [0.2125, 0.2125, -0.2125, -0.2125]     # +-L/2 (base frame at the wheelbase centre)
      y: [0.295, -0.295, 0.295, -0.295]         # +-W/2
      radius: [0.0965]
      width: [0.128]                            # double wheels, 2 x 0.064 m
      velocity_scale: [1.0]
      effort_scale: [1.0]
    vehicle:
      mass_kg: 43.1                             # 36.54 + 4 x 1.64
      com_x: -0.012
      com_y: 0.0
      com_z: 0.06
    model:
      soil_preset: seed001_dry_sand             # or model.file: a DESIGN.md model file
      geometry: seed001                         # seed 001 eqs 9-10: depth z(theta), sigma = p(z)
      rear_angle_ratio: 0.4                     # seed 001: theta_2 = 0.4 theta_1
    alignment:
      max_odom_age_s: 0.25
      max_imu_age_s: 0.5
    kinematics:
      speed_eps_mps: 0.02
    estimator:
      enabled: true
      sample_period_s: 0.2
      wheel_inertia_kg_m2: 0.016                 # seed 001 Table 2 I_Wy: drive torque - I_w dw/dt fed to the estimator
    topics:
      joint_states: /joint_states
      odom: /odom
      imu: /imu
