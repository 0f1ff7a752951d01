# COVDN (VDN sum, CEM actions), keyed by env id: `python -m sb3_ma3po.zoo train --algo covdn --env <id>`.
# Values from the FACMAC paper's repository (oxwhirl/facmac, src/config/algs/covdn_pp.yaml; no MaMuJoCo file exists, so MaMuJoCo copies maddpg_mamujoco.yaml) unless marked "ours".
# FACMAC's agents on predator-prey are RNNs trained on batches of whole episodes; ours are MLPs trained on
# joint transitions, so episode counts are converted to transitions (x 25 steps). n_timesteps and
# learning_starts count joint env steps; buffer_size and batch_size joint transitions.

PredatorPrey-3a:
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # thesis budget (FACMAC t_max 2e6)
  learning_rate: !!float 1e-2     # FACMAC lr (and critic_lr) 0.01
  gamma: 0.85                     # FACMAC
  tau: 0.001                      # FACMAC target_update_tau (soft updates)
  exploration_noise: 0.1          # FACMAC act_noise (Gaussian)
  max_grad_norm: 0.5              # FACMAC grad_norm_clip
  batch_size: 800                 # FACMAC 32 episodes x 25 steps
  buffer_size: 125000             # FACMAC 5000 episodes x 25 steps
  learning_starts: 800            # ours: one batch; FACMAC trains from its first 32 episodes (no warm-up)
  n_envs: 1                       # FACMAC batch_size_run 1
  train_freq: 25                  # one episode between trainings (FACMAC learn_interval 1, episodic runner)
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64], optimizer_kwargs=dict(eps=0.01, weight_decay=1e-4))"
                                  # FACMAC rnn_hidden_dim 64 (our MLP: 2 layers, as their mlp agent),
                                  # optimizer_epsilon 0.01, weight_decay_factor 1e-4 (here Adam's L2 on every weight)
  env_kwargs:
    view_radius: 1.5              # FACMAC agent_view_radius

MaMuJoCo-Humanoid-9_8: &mamujoco
  policy: 'MlpPolicy'
  n_timesteps: !!float 4e6        # thesis budget
  learning_rate: !!float 1e-3     # FACMAC mamujoco lr (and critic_lr) 0.001
  gamma: 0.99                     # FACMAC
  tau: 0.001                      # FACMAC
  exploration_noise: 0.1          # FACMAC act_noise
  max_grad_norm: 0.5              # FACMAC
  batch_size: 100                 # FACMAC
  buffer_size: 1000000            # FACMAC
  learning_starts: 10000          # FACMAC start_steps (uniform random actions); it trains from buffer_warmup 1000
  n_envs: 1                       # FACMAC batch_size_run 1
  train_freq: 1                   # FACMAC: one update per transition (runner_scope transition)
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[400, 400], optimizer_kwargs=dict(eps=0.01, weight_decay=1e-4))"
                                  # FACMAC rnn_hidden_dim 400 (mlp agents / critics: 2 hidden layers)
  env_kwargs:
    agent_obsk: 1                 # ours: Gymnasium-Robotics' default, as for MA3PO (FACMAC used 0)

MaMuJoCo-HumanoidStandup-9_8:
  <<: *mamujoco                   # n_timesteps 4e6: thesis

MaMuJoCo-Ant-4x2:
  <<: *mamujoco                   # n_timesteps 4e6: thesis

MaMuJoCo-Walker2d-2x3:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis

MaMuJoCo-Hopper-3x1:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis

MaMuJoCo-HalfCheetah-6x1:
  <<: *mamujoco                   # not a thesis task (FACMAC's, MAPPO's and HARL's MaMuJoCo benchmark), 6 agents
  n_timesteps: !!float 1e6        # ours: the Hopper and Walker2d budget
