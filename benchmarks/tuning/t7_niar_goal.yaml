# c12's candidate on the test windows, once: mppi-niar with the goal critic at weight 3 (the NAR and
# hybrid presets' weight, for the same reason: phi3, the model's density of the robot's plan, favours a
# robot that slows down), beside the shipped mppi-niar in the same run so that the two pair up
version: 1
split: test
reps: 2
planners:
  - name: mppi-niar
  - {name: mppi-niar, params: {critics: {goal: {weight: 3.0}}}}
