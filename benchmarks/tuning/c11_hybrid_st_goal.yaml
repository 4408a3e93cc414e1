# On the dense tuning split, bench version 3: c10's goal weight for cem-hybrid-st. It shares
# cem-hybrid's phi3 (NAR's density of the robot's plan) and its timeouts (11.2 % on the test, README,
# bench v3 ablations); c10 and t5 moved cem-hybrid's goal weight from 1 to 3.
version: 1
split: tune-dense
reps: 2
planners:
  - name: cem-hybrid-st
  - {name: cem-hybrid-st, params: {critics: {goal: {weight: 3.0}}}}
