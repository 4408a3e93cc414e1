# DWA through the synthetic crossing flows (scenarios/crowds/crossing.txt), people tangible.
version: 1
name: crossing_crowd
timeout_s: 18.0
goal: {x: 10.0, y: 0.0}
people: {file: ../crowds/crossing.txt, body: capsule}
planner: {name: dwa}
