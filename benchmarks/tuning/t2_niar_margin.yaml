# the candidate c5 selects: mppi-niar without phi3 and with the collision critic's gamma at 0.3 m, run once
# on the test windows (the 412, 2 repetitions, as t1)
version: 1
split: test
reps: 2
planners:
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}, collision: {gamma_m: 0.3}}}}
