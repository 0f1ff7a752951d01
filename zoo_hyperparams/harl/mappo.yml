# MAPPO in HARL's observation setting (every agent observes the global state and its id: env_kwargs
# observe_state), the setting of HARL's published MaMuJoCo curves, with the values measured in it:
#   python scripts/run_experiments.py --algos mappo --envs MaMuJoCo-Hopper-3x1:observe_state=True --conf zoo_hyperparams/harl
#   python -m sb3_ma3po.zoo train --algo mappo --env MaMuJoCo-Hopper-3x1 -conf zoo_hyperparams/harl/mappo.yml
# Every value is that of ../mappo.yml's entry (a test checks that), with the setting's env_kwargs and budget; a
# value tuned for this setting alone would go here. ma3po.yml holds the same values and the intrinsic part's.

MaMuJoCo-Hopper-3x1:
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # ours: the budget of HARL's 2M figure (≈3.2k) that issue 12 compares with
  learning_rate: !!float 1e-3     # thesis (alpha), as ../mappo.yml
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis, as ../mappo.yml
  n_envs: 8                       # as ../mappo.yml
  n_steps: 512                    # as ../mappo.yml
                                  # 16 copies x 256 steps: 2782 vs 2948 (10 seeds, p = 0.61), one break of ten
                                  # against two ("What was tried" item 32)
  batch_size: 256                 # as ../mappo.yml
  n_epochs: 10                    # as ../mappo.yml
  gamma: 0.995                    # as ../mappo.yml
  gae_lambda: 0.95                # as ../mappo.yml
  normalize: true                 # as ../mappo.yml
  lr_target_kl: 0.01              # as ../mappo.yml: in this setting 2874 +- 845 (5 seeds) vs 2329 (3 seeds) at 2M
                                  # without it ("What was tried" item 25); ten seeds 2948 +- 380 (item 30)
                                  # target_kl 0.02 (PPO's early stop, not set): 3035 +- 568 on top, ten seeds (p = 0.78;
                                  # the breaks it was meant to stop begin before the phase of large KL; item 30);
                                  # target_kl 0.01: 2961 +- 330 (ten seeds, p = 0.95; evaluated 3146 vs 3392), and
                                  # more runs slide below 1000 (5 of 10, 3 with 0.02, 2 without): the phases of
                                  # large KL are what corrects a start that has begun to fall (item 31)
  max_grad_norm: 0.5              # SB3's, as ../mappo.yml: with 10, 2419 vs 3292 on seeds 0-2 at 2M (p = 0.15;
                                  # 67% of the last episodes full length against 89%) ("What was tried" item 27)
  env_kwargs:
    agent_obsk: 1                 # as ../mappo.yml (observe_state replaces the observations it shapes)
    observe_state: true           # HARL's setting: each agent observes the global state and its one-hot id
