# c11's candidate on the test windows, once: cem-hybrid-st with the goal weight 3 (cem-hybrid's since
# t5), beside the shipped cem-hybrid-st's bench v3 row in the README.
version: 1
split: test
reps: 1
planners:
  - {name: cem-hybrid-st, params: {critics: {goal: {weight: 3.0}}}}
