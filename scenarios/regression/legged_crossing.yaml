# Walking people with legs (the default body), tangible, through the synthetic crossing flows, and a
# robot driven open loop at 0.6 m/s straight into them: the legged figures' gait, their contacts
# with the robot (feet and legs push it) and the lidar's leg clusters, with no planner decisions.
version: 1
name: legged_crossing
timeout_s: 16.0
goal: {x: 50.0, y: 0.0}
people: {file: ../crowds/crossing.txt}
planner: {name: constant, params: {v_mps: 0.6}}
