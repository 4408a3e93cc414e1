# On the dense tuning split, bench version 3, after c8: more people still (20), and phi3 back on (the
# paper's MPPI-NIAR) with the velocity NIAR and 10 people
version: 1
split: tune-dense
reps: 2
planners:
  - {name: mppi, params: {max_people: 20}}
  - {name: mppi-niar, params: {max_people: 20, predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
  - {name: mppi-niar, params: {max_people: 10, predictor_params: {weights: planner/weights/niar_v.pt}}}
