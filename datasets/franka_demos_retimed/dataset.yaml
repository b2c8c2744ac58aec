format: geods-dataset/1
name: franka_demos_retimed
dimension: 3
units: m
attractor: [0.38276185714285715, -0.6745414285714286, 0.10267071428571427]
source: 7 kinesthetic demonstrations on a Franka Emika robot, 100 Hz, from nash169/learn-embedding (MIT
  licence, (c) Bernardo Fichera), converted to CSV
columns: t,x1,x2,x3,v1,v2,v3,a1,a2,a3
files: [demo_1.csv, demo_2.csv, demo_3.csv, demo_4.csv, demo_5.csv, demo_6.csv, demo_7.csv]
meta:
  sampling_hz: 100
  positions: the recorded end-effector path (Savitzky-Golay smoothed), resampled at the speed min(retime_gain
    * distance to its end point, retime_speed)
  derivatives: scipy.signal.savgol_filter of the positions
  velocity: retimed
  window: 21
  polyorder: 3
  decimals: 6
  retime_gain: 1.0
  retime_speed: 0.4
  retime_accel: null
  attractor_rule: mean end point of the demonstrations
  raw_files: [demo_1.csv, demo_2.csv, demo_3.csv, demo_4.csv, demo_5.csv, demo_6.csv, demo_7.csv]
