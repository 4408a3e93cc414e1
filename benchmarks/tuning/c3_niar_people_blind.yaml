# people forecast without the robot among their neighbours (as the replay's people ignore it), with phi3 at 1, 0.3, off
version: 1
split: tune
reps: 2
planners:
  - {name: mppi-niar, params: {predictor_params: {people_see_robot: false}}}
  - {name: mppi-niar, params: {predictor_params: {people_see_robot: false}, critics: {imitation: {weight: 0.3}}}}
  - {name: mppi-niar, params: {predictor_params: {people_see_robot: false}, critics: {imitation: {enabled: false}}}}
