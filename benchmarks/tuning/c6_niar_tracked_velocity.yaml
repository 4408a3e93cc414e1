# mppi-niar with a NIAR that reads the tracked velocity (twin train niar --tracked-velocity, trained on
# windows at every phase of the 0.4 s step), phi3 on and off, on the tuning split (c6 in the log). It ran
# that command's first weights, trained at git 95b83c5 (before the biwi_eth velocity fix) into
# renders/train/niar_v.pt; the shipped planner/weights/niar_v.pt is their retrain
version: 1
split: tune
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {weights: renders/train/niar_v.pt}}}
  - {name: mppi-niar, params: {predictor_params: {weights: renders/train/niar_v.pt}, critics: {imitation: {enabled: false}}}}
