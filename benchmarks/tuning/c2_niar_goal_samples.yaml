# ComputeHumanGoals' sample count against the closed-loop forecast error (the tuning split)
version: 1
split: tune
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {goal_samples: 4}}}
  - {name: mppi-niar, params: {predictor_params: {goal_samples: 64}}}
