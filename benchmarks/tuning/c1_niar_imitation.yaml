# mppi against mppi-niar, with and without phi3 (imitation), on the tuning split
version: 1
split: tune
reps: 2
planners:
  - name: mppi
  - name: mppi-niar
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}}}}
