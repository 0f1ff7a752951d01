# MA3PO in HARL's observation setting (every agent observes the global state and its id: env_kwargs
# observe_state), the setting of HARL's published MaMuJoCo curves, with the values measured in it:
#   python scripts/run_experiments.py --algos ma3po --envs MaMuJoCo-Hopper-3x1:observe_state=True --conf zoo_hyperparams/harl
#   python -m sb3_ma3po.zoo train --algo ma3po --env MaMuJoCo-Hopper-3x1 -conf zoo_hyperparams/harl/ma3po.yml
# Every value is that of ../ma3po.yml's entry (a test checks that), with the setting's env_kwargs and budget; a
# value tuned for this setting alone would go here. Equal to mappo.yml but for the intrinsic part.

MaMuJoCo-Hopper-3x1:
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # ours: the budget of HARL's 2M figure (≈3.2k) that issue 12 compares with
  learning_rate: !!float 1e-3     # thesis (alpha), as ../ma3po.yml
  intrinsic_coef: 0.1             # as ../ma3po.yml
  intrinsic_lr: !!float 1e-3      # as ../ma3po.yml
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis, as ../ma3po.yml
  n_envs: 8                       # as ../ma3po.yml
  n_steps: 512                    # as ../ma3po.yml
  batch_size: 256                 # as ../ma3po.yml
  n_epochs: 10                    # as ../ma3po.yml
  gamma: 0.995                    # as ../ma3po.yml
  gae_lambda: 0.95                # as ../ma3po.yml
  normalize: true                 # as ../ma3po.yml
  lr_target_kl: 0.01              # as ../ma3po.yml: MAPPO's values (zoo_hyperparams/harl/mappo.yml)
                                  # ("What was tried" item 25)
  max_grad_norm: 0.5              # SB3's, as ../ma3po.yml and MAPPO's (zoo_hyperparams/harl/mappo.yml: MAPPO
                                  # with 10 slid in this setting; "What was tried" item 27)
  env_kwargs:
    agent_obsk: 1                 # as ../ma3po.yml (observe_state replaces the observations it shapes)
    observe_state: true           # HARL's setting: each agent observes the global state and its one-hot id
