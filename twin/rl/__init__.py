"""The paper's RL baselines trained in the twin: TD3 online in `twin.gym` (stable-baselines3), TD3+BC and
CQL offline from the recorded people (d3rlpy); `twin train td3|td3-bc|cql`. The `rl` extra trains; the
policies they export (`planner.models.policy`) run with torch alone."""
