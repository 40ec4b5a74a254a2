# AACHER with the dissertation's setup (sections 4.7 and 4.8.2), in rl-zoo3's format.
# Train:  aacher-zoo train --algo aacher --env FetchPush-v4 -conf zoo_configs/aacher.yml [--variant A20C20]
# The defaults below are A10C10; --variant A{D}C{P} sets n_actors/n_critics (A1C1 is baselines' DDPG+HER).
#
# One epoch = 15 cycles; a cycle = 2 episodes of 50 steps per env (train_freq 100 steps), then 15 gradient steps
# (the authors' code; the text says 20). 25 epochs with one env = 37,500 env steps. The authors ran 6 workers
# (num_cpu), i.e. 225,000 env steps: add `-params n_envs:6 n_timesteps:225000` for that budget.
# tau 0.05 is the authors' code (polyak 0.95); the text says 0.01. It is applied as the authors' code does: once per
# cycle (target_update_interval: 15), with simultaneous gradients, Xavier-uniform weights and baselines' normaliser
# (docs/aacher.md, "Two schedules"); drop those keys for SB3's update after every gradient step.

FetchReach-v4: &aacher-paper
  n_timesteps: 37500
  policy: MultiInputPolicy
  n_envs: 1
  n_actors: 10
  n_critics: 10
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.98
  tau: 0.05
  action_l2: 1.0
  clip_return: true
  noise_eps: 0.2
  random_eps: 0.3
  learning_starts: 0
  train_freq: [100, step]
  gradient_steps: 15
  target_update_interval: 15   # one Polyak update per cycle, as the authors' code
  simultaneous_gradients: true
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=5.0, raw_clip_obs=200.0, std_eps=0.01)"
  replay_buffer_class: FastHerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256, 256], layer_norm=False, weight_init='xavier_uniform')"

FetchPush-v4:
  <<: *aacher-paper

FetchSlide-v4:
  <<: *aacher-paper

FetchPickAndPlace-v4:
  <<: *aacher-paper

# --gym-packages aubo_envs
AuboReach-v0:
  <<: *aacher-paper

AuboReachFixed-v0:
  <<: *aacher-paper

DoorOpening-v0:
  <<: *aacher-paper
