# A UNIV (students003) window, people intangible as in the paper's protocol; needs the data dir.
version: 1
name: univ_window
timeout_s: 15.0
robot:
  start: {x: 2.0, y: 7.0, yaw_rad: 0.0}
goal: {x: 12.0, y: 7.0}
people: {dataset: univ/test/students003.txt, start_s: 100.0, tangible: false, body: capsule}
planner: {name: dwa}
