# c8 and c9's candidates on the test windows, once: mppi with 20 people (the best constant-velocity
# planner on the dense tuning split) and mppi-niar without phi3, with the velocity NIAR and 10 people
# (the best learned one there)
version: 1
split: test
reps: 2
planners:
  - {name: mppi, params: {max_people: 20}}
  - {name: mppi-niar, params: {max_people: 10, predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
