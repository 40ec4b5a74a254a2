# DDPG+HER with OpenAI baselines' defaults (the dissertation's section 3.5; Table 3.1, column DDPG+HER), for the `ddpg_her`
# algorithm of aacher-zoo (baselines DDPG+HER: AACHER with one actor and one critic, action L2 and clipped target):
#   aacher-zoo train --algo ddpg_her --env FetchPush-v4 -conf zoo_configs/ddpg_her.yml
# An epoch is n_cycles x [2 episodes of 50 steps per env (train_freq 100 steps), then 40 gradient steps];
# n_cycles is 50, and 10 for the reach tasks. n_timesteps below is 50 epochs with one env.
# Baselines' polyak p = 0.95 is SB3's tau = 1 - p = 0.05, applied as the authors' code does: once per cycle, after
# its 40 gradient steps (target_update_interval: 40), with both gradients taken before either step, Xavier-uniform
# weights and baselines' normaliser (docs/aacher.md, "Two schedules").

FetchPush-v4: &ddpg-baselines
  n_timesteps: 250000
  policy: MultiInputPolicy
  n_envs: 1
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  critic_learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.98
  tau: 0.05
  noise_eps: 0.2
  random_eps: 0.3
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
  <<: *ddpg-baselines

FetchPickAndPlace-v4:
  <<: *ddpg-baselines

DoorOpening-v0:
  <<: *ddpg-baselines

# 10 cycles per epoch for the reach tasks: 50 epochs = 50,000 steps.
FetchReach-v4: &ddpg-baselines-reach
  <<: *ddpg-baselines
  n_timesteps: 50000

AuboReach-v0:
  <<: *ddpg-baselines-reach

AuboReachFixed-v0:
  <<: *ddpg-baselines-reach
