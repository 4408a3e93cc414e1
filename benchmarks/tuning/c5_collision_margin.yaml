# the collision critic's gamma (a centre distance) against the robot's real footprint: contact with a
# person starts at 0.378 m between centres (robot 0.178 m + person 0.2 m); the paper's 0.2 m suits its
# point metrics. On the tuning split, after observations carry the tracked velocity (c5 in the log)
version: 1
split: tune
reps: 2
planners:
  - {name: mppi, params: {critics: {collision: {gamma_m: 0.3}}}}
  - {name: mppi, params: {critics: {collision: {gamma_m: 0.38}}}}
  - {name: mppi-niar, params: {critics: {imitation: {enabled: false}, collision: {gamma_m: 0.3}}}}
