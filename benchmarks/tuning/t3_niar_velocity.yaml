# c6's candidate on the test windows, once (t3 in the log ran at git 463ee32, with the first training of
# the velocity NIAR; the file is now its retrain, planner/weights/README.md): mppi-niar without phi3, its NIAR the one that reads the
# tracked velocity (planner/weights/niar_v.pt, `twin train niar --tracked-velocity`); t1 is the same
# with the shipped NIAR
version: 1
split: test
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {weights: planner/weights/niar_v.pt}, critics: {imitation: {enabled: false}}}}
