# AACHER tuned on this project's own runs, in rl-zoo3's format: settings that beat the paper's setup (aacher.yml)
# in our measurements. Only env ids with such a measurement are here.
# Train:  aacher-zoo train --algo aacher --env FetchPush-v4 -conf zoo_configs/aacher_tuned.yml
#
# FetchPush-v4: the best candidate of docs/results/beyond_fetchpush.md ("AACHER A1C1 GA B2048 UTD0.4"): Table 3.1's
# GA values (ddpg_her_ga.yml) with one actor and one critic, batch 2048 and 40 gradient steps per 100 env steps.
# Within 100,000 env steps (one env) its 3 seeds reached best test successes of 0.76, 0.56 and 0.18 (final 0.53, 0.60
# and 0.12 over 100 episodes; do-nothing floor 0.05). The paper's AACHER values stayed at the floor: with 2 actors
# and 5 critics at UTD 1 they reached 0.16 within the same 100k, and the paper's A10C10 schedule ended at 0.06 after
# 225,000 (docs/results/table_4_1.md). With these values on seed 0, a slower target (tau 0.05) and layer norm were
# worse, and two critics left the floor about 30,000 env steps later for the same final success (0.54), so D = P = 1
# here, i.e. baselines' DDPG+HER run through AACHER. It does not reach the issue's 0.85 within 100k.

FetchPush-v4:
  n_timesteps: 100000
  policy: MultiInputPolicy
  n_envs: 1
  n_actors: 1
  n_critics: 1
  learning_rate: !!float 1e-3
  actor_learning_rate: !!float 1e-3
  critic_learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 2048
  gamma: 0.928
  tau: 0.516
  noise_eps: 0.597
  random_eps: 0.1
  action_l2: 1.0
  clip_return: true
  learning_starts: 0
  train_freq: [100, step]
  gradient_steps: 40
  normalize: "dict(norm_obs=True, norm_reward=False, clip_obs=5.0)"
  replay_buffer_class: FastHerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256, 256])"
