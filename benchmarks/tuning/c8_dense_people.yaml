# On the dense tuning split, bench version 3: how many people the planners plan with. Most paper-rule
# collisions on the test come from the side or behind while the robot drives near its top speed
# (benchmarks/tuning/collisions.py); with the paper's 5 nearest within 5 m, in a crowd of 30-50 a
# person closing in from behind can be left out. Also the velocity NIAR (planner/weights/niar_v.pt).
version: 1
split: tune-dense
reps: 2
planners:
  - name: mppi
  - {name: mppi, params: {max_people: 10}}
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}}}}
  - {name: mppi-niar, params: {predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
  - {name: mppi-niar, params: {max_people: 10, predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
