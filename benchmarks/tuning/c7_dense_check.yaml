# Does the dense tuning split (the tune recordings superposed, 27 people on stage at a takeover against
# the test's 48) rank candidates as the test did? The test's order (README, t1, t2): mppi 91.5 >
# mppi-niar phi3 off 89.8 > mppi-niar (shipped) 85.7 ~ phi3 off with gamma 0.3 84.6; the sparse
# tune split ranked the last one first (c5)
version: 1
split: tune-dense
reps: 2
planners:
  - name: mppi
  - name: mppi-niar
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}}}}
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}, collision: {gamma_m: 0.3}}}}
