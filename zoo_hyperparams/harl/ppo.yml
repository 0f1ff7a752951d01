# IPPO (SB3's PPO per agent) in HARL's observation setting (every agent observes the global state and its id:
# env_kwargs observe_state), the setting of HARL's published MaMuJoCo curves:
#   python scripts/run_experiments.py --algos ppo --envs MaMuJoCo-Hopper-3x1:observe_state=True --conf zoo_hyperparams/harl
#   python -m sb3_ma3po.zoo train --algo ppo --env MaMuJoCo-Hopper-3x1 -conf zoo_hyperparams/harl/ppo.yml
# Every value is that of ../ppo.yml's entry (a test checks that), with the setting's env_kwargs and budget.

MaMuJoCo-Hopper-3x1:
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # ours: the budget of HARL's 2M figure (≈3.2k) that issue 12 compares with
  learning_rate: !!float 1e-3     # as ../ppo.yml
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"  # as ../ppo.yml
  n_envs: 8                       # as ../ppo.yml
  n_steps: 512                    # as ../ppo.yml
  batch_size: 768                 # as ../ppo.yml: 256 joint transitions x 3 agents
  n_epochs: 10                    # as ../ppo.yml
  gamma: 0.995                    # as ../ppo.yml
  gae_lambda: 0.95                # as ../ppo.yml
  normalize: true                 # as ../ppo.yml
  env_kwargs:
    agent_obsk: 1                 # as ../ppo.yml (observe_state replaces the observations it shapes)
    observe_state: true           # HARL's setting: each agent observes the global state and its one-hot id
