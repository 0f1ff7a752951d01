# IPPO baseline: SB3's PPO shared by all agents of a make_ma_vec_env env (independent learners with one policy
# and one decentralised critic, no global state): `python -m sb3_ma3po.zoo train --algo ppo`.
# Not in the thesis: every value copies zoo_hyperparams/mappo.yml, so IPPO vs MAPPO isolates the centralised
# critic.
# n_timesteps counts joint env steps (the zoo's `ppo` is sb3_ma3po.IPPO); batch_size keeps PPO's meaning, agent
# rows, so it is MAPPO's batch_size times n_agents: the same agent samples per gradient step.

PredatorPrey-3a:
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # thesis budget
  learning_rate: !!float 1e-3     # as MAPPO's and MA3PO's: 5 seeds at 300k, 6.38 (4.7, 4.1, 8.4, 6.0, 8.7) vs 2.02
                                  # (1.5-2.6) with the thesis' 1e-2, the value before (p = 0.009); MAPPO 4.88 at 1e-3
                                  # (docs/results/README.md, Predator-prey). Before this, IPPO's predator-prey ran with
                                  # 1e-2: add -params learning_rate:0.01 to rerun the older IPPO predator-prey results
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"  # thesis size
  n_envs: 8                       # as MAPPO's (zoo_hyperparams/mappo.yml)
  n_steps: 256                    # as MAPPO's (zoo_hyperparams/mappo.yml)
  batch_size: 1536                # 512 joint transitions x 3 predators
  n_epochs: 5                     # as MAPPO's (zoo_hyperparams/mappo.yml)
  gamma: 0.99                     # as MAPPO's (zoo_hyperparams/mappo.yml)
  gae_lambda: 0.95                # as MAPPO's (zoo_hyperparams/mappo.yml)
  env_kwargs:
    view_radius: 1.5

MaMuJoCo-Humanoid-9_8: &mamujoco
  policy: 'MlpPolicy'
  n_timesteps: !!float 4e6        # thesis budget
  learning_rate: !!float 3e-4     # ours, as MAPPO's: with the thesis' 1e-3 (kept by Hopper below and thesis/)
                                  # IPPO's approximate KL per iteration is 0.4-6.4 on Humanoid; 3 seeds at 2M with
                                  # 3e-4: 1542, 2050, 2501, vs 667 with 1e-3 (seed 0); 3e-4 won on Ant and Walker2d
                                  # below too
                                  # (docs/results/README.md)
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"  # thesis size
  n_envs: 8                       # as MAPPO's (zoo_hyperparams/mappo.yml)
  n_steps: 512                    # as MAPPO's (zoo_hyperparams/mappo.yml)
  batch_size: 512                 # 256 joint transitions x 2 agents
  n_epochs: 10                    # as MAPPO's (zoo_hyperparams/mappo.yml)
  gamma: 0.99                     # as MAPPO's (zoo_hyperparams/mappo.yml)
  gae_lambda: 0.95                # as MAPPO's (zoo_hyperparams/mappo.yml)
  normalize: true                 # as MAPPO's (zoo_hyperparams/mappo.yml)
  env_kwargs:
    agent_obsk: 1

MaMuJoCo-HumanoidStandup-9_8:
  <<: *mamujoco                   # 2 agents, n_timesteps 4e6, learning_rate 3e-4 as Humanoid

MaMuJoCo-Ant-4x2:
  <<: *mamujoco
  batch_size: 1024                # 256 joint transitions x 4 agents: not MAPPO's 128 here, because IPPO with the
                                  # same 128 x 4 = 512 was lower on both seeds run, 1484 and 1367 vs 1896 and 1512
                                  # (1M; docs/results/README.md, "What was tried" item 26)
  learning_rate: !!float 3e-4     # ours: the thesis' 1e-3 oversteps on Ant (approximate KL 0.02-9.6 per
                                  # iteration, 19-35% of the samples clipped); 3 seeds at 1M: 1668 vs 1446
                                  # (docs/results/README.md, Ant 4x2)
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"  # thesis size; the initial std 1,
                                  # not MAPPO's 0.61 (log_std_init -0.5): with it IPPO 1603 vs 1668 (5 seeds vs 3,
                                  # p = 0.68) ("What was tried" item 28)

MaMuJoCo-Walker2d-2x3:
  <<: *mamujoco                   # 2 agents
  n_timesteps: !!float 1e6        # thesis budget
  learning_rate: !!float 1e-3     # as MAPPO's and MA3PO's (thesis alpha), with gamma 0.995 below
  gamma: 0.995                    # as MAPPO's and MA3PO's: 3 seeds at 1M, 3015 (3137, 3207, 2701) vs 1375 (1427,
                                  # 1454, 1244) with 3e-4 and gamma 0.99, the values before (p = 0.004); at gamma
                                  # 0.99, 1e-3 gave 645 (613-704). MAPPO at the same values: 3184 (docs/results/README.md,
                                  # "What was tried" item 18). Before this, IPPO's Walker2d ran with 3e-4 and 0.99: add
                                  # -params learning_rate:0.0003 gamma:0.99 to rerun the older IPPO Walker2d results

MaMuJoCo-Hopper-3x1:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis budget
  learning_rate: !!float 1e-3     # as MAPPO's (thesis alpha; zoo_hyperparams/mappo.yml)
  batch_size: 768                 # 256 joint transitions x 3 agents
  gamma: 0.995                    # as MAPPO's (zoo_hyperparams/mappo.yml); on IPPO, 3 seeds at 1M: 1612 (1817, 1149,
                                  # 1869) vs 1043 with 0.99 (p = 0.12), evaluated 2079 vs 1037 (p = 0.04)
                                  # (docs/results/README.md, "What was tried" item 13)

MaMuJoCo-HalfCheetah-6x1:
  <<: *mamujoco                   # not a thesis task (FACMAC's, MAPPO's and HARL's MaMuJoCo benchmark), 6 agents
  n_timesteps: !!float 1e6        # ours: the Hopper and Walker2d budget
  learning_rate: !!float 1e-3     # as MAPPO's (thesis alpha; zoo_hyperparams/mappo.yml)
  batch_size: 1536                # 256 joint transitions x 6 agents
