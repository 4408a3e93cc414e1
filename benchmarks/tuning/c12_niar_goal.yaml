# On the dense tuning split, bench version 3: the goal critic's weight for the NIAR presets that keep
# phi3 (the NIAR density of the robot's plan). On the test `cem-niar` times out in 8.3 % of episodes and
# `mppi-niar` in 3.0 % (README), against 0.7 and 0.2 % in the paper, as the hybrid presets did before
# their goal weight moved to 3 (c10, c11).
version: 1
split: tune-dense
reps: 2
planners:
  - name: cem-niar
  - {name: cem-niar, params: {critics: {goal: {weight: 3.0}}}}
  - name: mppi-niar
  - {name: mppi-niar, params: {critics: {goal: {weight: 3.0}}}}
