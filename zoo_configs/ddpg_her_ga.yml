# DDPG+HER with the GA-found hyperparameters of the dissertation's Table 3.1 (GA+DDPG+HER), in rl-zoo3's format:
#   aacher-zoo train --algo ddpg_her --env FetchPush-v4 -conf zoo_configs/ddpg_her_ga.yml
# Table 3.1 gives baselines' polyak p; SB3's tau = 1 - p. The rest of the setup is zoo_configs/ddpg_her.yml's,
# the authors' schedule included: tau is applied once per cycle (target_update_interval = gradient_steps), so the
# GA's polyak means what it meant in the authors' code. Drop target_update_interval and simultaneous_gradients for
# SB3's update after every gradient step (docs/aacher.md, "Two schedules").

FetchPush-v4: &ga-fetch   # column "GA (all envs but Aubo)": gamma 0.928, polyak 0.484, random_eps 0.1, noise_eps 0.597
  n_timesteps: 250000
  policy: MultiInputPolicy
  n_envs: 1
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  critic_learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.928
  tau: 0.516
  noise_eps: 0.597
  random_eps: 0.1
  action_l2: 1.0
  clip_return: true
  learning_starts: 0
  train_freq: [100, step]
  gradient_steps: 40
  target_update_interval: 40   # one Polyak update per cycle, as the authors' code
  simultaneous_gradients: true
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=5.0, raw_clip_obs=200.0, std_eps=0.01)"
  replay_buffer_class: FastHerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256, 256], weight_init='xavier_uniform')"

FetchSlide-v4:
  <<: *ga-fetch

FetchPickAndPlace-v4:
  <<: *ga-fetch

DoorOpening-v0:
  <<: *ga-fetch

FetchReach-v4:
  <<: *ga-fetch
  n_timesteps: 50000

AuboReachFixed-v0:        # column "GA (Aubo fixed goal)": gamma 0.949, polyak 0.924, random_eps 0.584, noise_eps 0.232
  <<: *ga-fetch
  n_timesteps: 50000
  gamma: 0.949
  tau: 0.076
  random_eps: 0.584
  noise_eps: 0.232

AuboReach-v0:             # column "GA (Aubo random goal)": gamma 0.988, polyak 0.924, random_eps 0.912, noise_eps 0.748
  <<: *ga-fetch
  n_timesteps: 50000
  gamma: 0.988
  tau: 0.076
  random_eps: 0.912
  noise_eps: 0.748
