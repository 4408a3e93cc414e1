# On the dense tuning split, bench version 3: the goal critic's weight for the tuned presets. On the test
# they time out in 0.6 and 0.7 % of the episodes (README), against issue 12's goal of at most 0.5 %; t7
# showed that for mppi-niar with phi3 a goal weight of 3 turned timeouts into collisions, so the
# question is whether the presets without phi3 gain from it.
version: 1
split: tune-dense
reps: 2
planners:
  - name: mppi-tuned
  - {name: mppi-tuned, params: {critics: {goal: {weight: 3.0}}}}
  - name: mppi-niar-tuned
  - {name: mppi-niar-tuned, params: {critics: {goal: {weight: 3.0}}}}
