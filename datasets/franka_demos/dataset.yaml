format: geods-dataset/1
name: franka_demos
dimension: 3
units: m
attractor: [0.38276185714285715, -0.6745414285714286, 0.10267071428571427]
source: 7 kinesthetic demonstrations on a Franka Emika robot, 100 Hz, from nash169/learn-embedding (MIT
  licence, (c) Bernardo Fichera), converted to CSV
columns: t,x1,x2,x3,v1,v2,v3,a1,a2,a3
files: [demo_1.csv, demo_2.csv, demo_3.csv, demo_4.csv, demo_5.csv, demo_6.csv, demo_7.csv]
meta:
  sim_task_offset: [0, 0, 0.1]   # geods simulate raises the task 10 cm, as the authors' simulation did
  sampling_hz: 100
  positions: recorded end-effector x, y, z
  derivatives: scipy.signal.savgol_filter of the positions
  velocity: savgol
  window: 21
  polyorder: 3
  decimals: 6
  attractor_rule: mean end point of the demonstrations
  raw_files: [demo_1.csv, demo_2.csv, demo_3.csv, demo_4.csv, demo_5.csv, demo_6.csv, demo_7.csv]
