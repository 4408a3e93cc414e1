# c10's candidate on the test windows, once: cem-hybrid with the goal critic at weight 3 (the NAR
# presets' weight, for the same NAR density of the robot's plan)
version: 1
split: test
reps: 1
planners:
  - {name: cem-hybrid, params: {critics: {goal: {weight: 3.0}}}}
