# mppi-niar with a NIAR that reads the tracked velocity (twin train niar --tracked-velocity, trained on
# windows at every phase of the 0.4 s step), phi3 on and off, on the tuning split (c6 in the log; it ran
# with that command's first weights, from renders/train/, before they were retrained and shipped)
version: 1
split: tune
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {weights: planner/weights/niar_v.pt}}}
  - {name: mppi-niar, params: {predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
