# On the dense tuning split, bench version 3: the goal critic's weight for cem-hybrid. Its phi3 is NAR's
# density of the robot's plan, as in the NAR presets, whose goal weight 3 was chosen because that
# density favours a robot that slows down; cem-hybrid kept the default 1, and on the test it times out
# in 16 % of episodes (README, bench v3 ablations) against cem-nar's 1.2 %.
version: 1
split: tune-dense
reps: 2
planners:
  - name: cem-hybrid
  - {name: cem-hybrid, params: {critics: {goal: {weight: 3.0}}}}
