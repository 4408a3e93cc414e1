# the candidate c1-c3 select: mppi-niar without phi3, run once on the test windows (the 412, 2 repetitions)
version: 1
split: test
reps: 2
planners:
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}}}}
