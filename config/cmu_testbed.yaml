# terramech node parameters for the CMU single-wheel testbed (robomechanics/3d-terramechanics:
# smooth wheel, radius 0.058 m, width 0.05 m; carriage speed about 10 mm/s; the carriage lets the
# wheel float on about 20 N of load). data/cmu_single_wheel/SOURCE.md.
# A testbed is a one-wheel "vehicle": the carriage twist is the odometry (topic /odom, x forward),
# the wheel's normal load is vehicle.mass_kg * g (set it to the load the carriage puts on the wheel),
# there is no IMU (level soil bin).
# Start:   terramech_node --ros-args --params-file config/cmu_testbed.yaml
/**/terramech_node:
  ros__parameters:
    wheels:
      names: [wheel]
      joints: [wheel_joint]
      x: [0.0]
      y: [0.0]
      radius: [0.058]
      width: [0.05]
    vehicle:
      mass_kg: 2.04                             # 20 N / 9.80665 m/s^2
    model:
      # The CMU sand is not named upstream. A model calibrated on the CMU data ships with terramech_core:
      #   file: <absolute path>/src/terramech_core/terramech_core/data/cmu/calibration.yaml
      # (docs/cmu_data.md); without it, seed 001's dry sand:
      soil_preset: seed001_dry_sand
    kinematics:
      speed_eps_mps: 0.002                      # the carriage moves at 10 mm/s
    alignment:
      max_odom_age_s: 0.5
    tilt:
      source: none
    topics:
      joint_states: /joint_states
      odom: /odom
      imu: ""
