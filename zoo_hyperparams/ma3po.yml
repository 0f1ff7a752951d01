# MA3PO, keyed by env id: `python -m sb3_ma3po.zoo train --algo ma3po --env <id>`.
# From the thesis (Section 5.0.2): intrinsic_lr (beta) 1e-3, learning_rate
# (alpha) 1e-2 on predator-prey and 1e-3 on MaMuJoCo, one hidden layer of 64 ReLU units for every network,
# and the budgets (n_timesteps, in joint env steps). Every value marked "ours" the thesis does not state.
# Schedules work as in rl_zoo3, for intrinsic_lr too (`intrinsic_lr: lin_1e-3`).

PredatorPrey-3a: &predator-prey
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # thesis
  learning_rate: !!float 1e-3     # ours (the thesis' alpha 1e-2 is in thesis/): 300k steps, 1e-3 (5 seeds) vs 1e-2
                                  # (3 seeds): MA3PO 4.68 vs 3.57, MAPPO 4.88 vs 2.97 (p = 0.22, 0.18; evaluated
                                  # MAPPO 4.86 vs 1.67); the random policy gets ~0.9 (docs/results/README.md,
                                  # Predator-prey). The intrinsic-reward study's predator-prey runs used 1e-3
  intrinsic_coef: 0.1             # ours (lambda, relative to the team reward's running std, the class default;
                                  # the thesis' 1e-2 absolute is in thesis/ma3po.yml)
  intrinsic_lr: !!float 1e-3      # thesis (beta)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis
  n_envs: 8                       # ours: 8 env copies on 2 cores
  n_steps: 256                    # ours: 2048 joint transitions (~82 episodes of 25 steps) per rollout
  batch_size: 512                 # ours: joint transitions per minibatch (1536 agent samples)
  n_epochs: 5                     # ours; with n_steps and batch_size, the setup of the learning test
  gamma: 0.99                     # ours (SB3's default)
  gae_lambda: 0.95                # ours (SB3's default)
  env_kwargs:
    view_radius: 1.5              # FACMAC (docs/algorithm.md, §Predator-prey)

MaMuJoCo-Humanoid-9_8: &mamujoco
  policy: 'MlpPolicy'
  n_timesteps: !!float 4e6        # thesis
  learning_rate: !!float 3e-4     # ours (the thesis' alpha is 1e-3, kept by Hopper below and thesis/): with 1e-3
                                  # the approximate KL per iteration is 0.4-3.8 on Humanoid; 3 seeds at 2M with
                                  # 3e-4: MAPPO 907, 840, 953, MA3PO 2607, 998, 1055, against 578 and 692 with
                                  # 1e-3 (seed 0); on Ant and Walker2d below too (docs/results/README.md)
  intrinsic_coef: 0.1             # ours (lambda, relative: the intrinsic reward's weight is 0.1 x the running
                                  # std of the team reward; the thesis' 1e-2 absolute is in thesis/ma3po.yml)
  intrinsic_lr: !!float 1e-3      # thesis (beta). With a delayed team reward (env_kwargs reward_delay) and
                                  # gamma 0.99, 1e-2 was better: Hopper 3x1 delayed 20, 10 seeds at 1M: 1444 vs
                                  # MAPPO's 697 (p = 0.02) and 1057 with 1e-3; a constant r_in of 0.7
                                  # (fixed_intrinsic_reward) did as well (1593), one of 2.0 better (Hopper 2157,
                                  # Walker2d delayed 2460 vs MAPPO's 509). At gamma 0.995 (Hopper's and Walker2d's
                                  # default) MAPPO's horizon makes up the gain: delayed Hopper beta 1e-2 2366 vs
                                  # MAPPO's 2449 (p = 0.89); delayed Walker2d 1e-3 2037, 1e-2 1453, MAPPO 1926
                                  # (5 seeds each; docs/results/README.md). Dense, 1e-2 was level or lower
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU, normalize_state=True)"
                                  # net_arch, activation_fn: thesis; the critic reads the global state (against
                                  # the agent-specific state, critic_input='agent_specific', MAPPO on Hopper 3x1,
                                  # 3 seeds, 1M: 1943 vs 1602, overlapping CIs); normalize_state (ours): Humanoid's
                                  # 348-d state has entries spread up to 332 and the raw-state critic explains
                                  # nothing for 10 iterations; MAPPO, 3 seeds at 2M: 1397 vs 900 raw, evaluated
                                  # 1440 vs 940 (p = 0.02) (docs/results/README.md, Humanoid); MA3PO's critic is
                                  # MAPPO's, so it takes the same setting (MA3PO, 3 seeds: 1159, 772, 1450,
                                  # where the raw state's gave 2607, 998, 1055; p = 0.51, neither way)
  n_envs: 8                       # ours
  n_steps: 512                    # ours: 4096 joint transitions per rollout
  batch_size: 256                 # ours: joint transitions per minibatch
  n_epochs: 10                    # ours (SB3 PPO's default)
  gamma: 0.99                     # ours
  gae_lambda: 0.95                # ours
  normalize: true                 # ours: VecNormalize (observations, rewards), as rl-zoo's MuJoCo PPO settings;
                                  # it does not normalise the global state (normalize_state above does)
  env_kwargs:
    agent_obsk: 1                 # Gymnasium-Robotics' and the original MaMuJoCo's default (FACMAC used 0)

MaMuJoCo-HumanoidStandup-9_8:
  <<: *mamujoco                   # n_timesteps 4e6: thesis; learning_rate 3e-4 and normalize_state as Humanoid
                                  # (the same 9|8 robot)

MaMuJoCo-Ant-4x2:
  <<: *mamujoco                   # n_timesteps 4e6: thesis
  learning_rate: !!float 3e-4     # ours: the thesis' 1e-3 oversteps on Ant (approximate KL 0.03-0.75 per
                                  # iteration, 21-33% of the samples clipped); 3 seeds at 1M, 3e-4 vs 1e-3: MAPPO
                                  # 1898 vs 1298, MA3PO 1597 vs 1344 (docs/results/README.md, Ant 4x2)
  batch_size: 128                 # ours, as MAPPO's: at 1M MA3PO 1949 vs 1597 with 256 (3 seeds, p = 0.048), MAPPO
                                  # 2049 vs 1865 (5 seeds, p = 0.16) (docs/results/README.md, "What was tried" item 26)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU, log_std_init=-0.5)"
                                  # net_arch, activation_fn: thesis; the raw state (normalize_state was level on Ant,
                                  # 1977 vs 1898, and on Walker2d, 1474 vs 1682; MAPPO, 3 seeds, 1M); log_std_init
                                  # (ours), as MAPPO's: MA3PO 2506 vs 1949 (5 seeds vs 3, p = 0.19), MAPPO 2183 vs 2049
                                  # (5 seeds, p = 0.27) ("What was tried" item 27); ten seeds each: MA3PO 2423, MAPPO
                                  # 2163 (p = 0.21; item 28); fifteen each: MAPPO 2162 (item 30), MA3PO 2380 (p =
                                  # 0.21; item 31). Until 2026-12-25 Ant
                                  # ran with the initial std 1 (-params "policy_kwargs:dict(net_arch=[64],activation_fn=nn.ReLU)")

MaMuJoCo-Walker2d-2x3:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis
  learning_rate: !!float 1e-3     # thesis (alpha): 3e-4 was lower, 3 seeds at 1M 1363 vs 2079 with 1e-3 (5 seeds)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state (normalize_state was
                                  # level on Ant, 1977 vs 1898, and on Walker2d, 1474 vs 1682; MAPPO, 3 seeds, 1M)
  gamma: 0.995                    # ours, as MAPPO's (zoo_hyperparams/mappo.yml: 3184 vs 1682, p = 0.004); MA3PO, 5
                                  # seeds at 1M: 2973 (3460, 3114, 2479, 3245, 2566) vs 2079 with 0.99 (p = 0.13).
                                  # Before this Walker2d ran with 0.99 (-params gamma:0.99 reruns those results)

MaMuJoCo-Hopper-3x1:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis
  learning_rate: !!float 1e-3     # thesis (alpha), as MAPPO's (zoo_hyperparams/mappo.yml)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state (Hopper's is 11-d;
                                  # normalize_state was measured there only with ValueNorm, one seed: 690 vs 993)
  gamma: 0.995                    # ours, as MAPPO's (zoo_hyperparams/mappo.yml: 2888 vs 1913, p = 0.004); MA3PO, 5
                                  # seeds at 1M: 2706 vs 2226 with 0.99 (p = 0.095), 300k 1765 vs 1028. Before
                                  # commit d098dcc (2026-12-24) Hopper ran with 0.99 (-params gamma:0.99 reruns
                                  # those results)
  lr_target_kl: 0.01              # ours, as MAPPO's (zoo_hyperparams/mappo.yml: HARL's setting 2874 vs 2329 at 2M);
                                  # MA3PO: dense 1M 2716 vs 2706 (5 seeds; it acts on seeds 1 and 4 only), HARL's
                                  # setting 2548 vs 3005 (3 seeds, p = 0.55; one seed slides to 1266) ("What was
                                  # tried" item 25). Earlier MA3PO Hopper results ran without (-params lr_target_kl:None)
                                  # max_grad_norm 10 (not set, as MAPPO's): MA3PO 2477 vs 2716 (5 seeds, p = 0.56; seed
                                  # 0 collapses after 900k) ("What was tried" item 28); MAPPO with it over ten seeds:
                                  # 2892 vs 2945 (p = 0.64; item 29)

MaMuJoCo-HalfCheetah-6x1:
  <<: *mamujoco                   # not a thesis task: FACMAC's, MAPPO's and HARL's MaMuJoCo benchmark, 6 agents of
                                  # one joint each; episodes never terminate (1000 steps), so a per-step bonus
                                  # cannot pay here (docs/results/README.md, HalfCheetah)
  n_timesteps: !!float 1e6        # ours: the Hopper and Walker2d budget
  learning_rate: !!float 1e-3     # thesis (its MaMuJoCo alpha), as Hopper's, another robot of one action per agent;
                                  # not tuned on HalfCheetah
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state, as Hopper and Walker2d
