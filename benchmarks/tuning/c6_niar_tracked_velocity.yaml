# mppi-niar with a NIAR that reads the tracked velocity (twin train niar --tracked-velocity, trained on
# windows at every phase of the 0.4 s step), phi3 on and off, on the tuning split; the weights are
# renders/train/niar_v.pt of that command (c6 in the log), not shipped
version: 1
split: tune
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {weights: renders/train/niar_v.pt}}}
  - {name: mppi-niar, params: {predictor_params: {weights: renders/train/niar_v.pt}, critics: {imitation: {enabled: false}}}}
