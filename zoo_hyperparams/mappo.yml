# MAPPO (MA3PO with the intrinsic part off), keyed by env id: `python -m sb3_ma3po.zoo train --algo mappo`.
# Every value equals zoo_hyperparams/ma3po.yml, so the two differ only by the intrinsic part (ablation 5.1.2).
# From the thesis (Section 5.0.2): learning_rate (alpha) 1e-3 on MaMuJoCo (its 1e-2 on predator-prey is in
# thesis/), one hidden layer of 64 ReLU units, the budgets (n_timesteps, joint env steps). Values marked "ours":
# see ma3po.yml.

PredatorPrey-3a: &predator-prey
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e6        # thesis
  learning_rate: !!float 1e-3     # ours (the thesis' 1e-2 is in thesis/): 300k steps, 4.88 (5 seeds) vs 2.97 with
                                  # 1e-2 (3 seeds, p = 0.18); see ma3po.yml
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis
  n_envs: 8                       # ours
  n_steps: 256                    # ours
  batch_size: 512                 # ours: joint transitions per minibatch
  n_epochs: 5                     # ours
  gamma: 0.99                     # ours
  gae_lambda: 0.95                # ours
  env_kwargs:
    view_radius: 1.5              # FACMAC (docs/algorithm.md, §Predator-prey)

MaMuJoCo-Humanoid-9_8: &mamujoco
  policy: 'MlpPolicy'
  n_timesteps: !!float 4e6        # thesis
  learning_rate: !!float 3e-4     # ours (the thesis' alpha is 1e-3, kept by Hopper below and thesis/): with 1e-3
                                  # the approximate KL per iteration is 0.4-3.8 on Humanoid; 3 seeds at 2M with
                                  # 3e-4: MAPPO 907, 840, 953, MA3PO 2607, 998, 1055, against 578 and 692 with
                                  # 1e-3 (seed 0); on Ant and Walker2d below too (docs/results/README.md)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU, normalize_state=True)"
                                  # net_arch, activation_fn: thesis; the critic reads the global state (against
                                  # the agent-specific state, critic_input='agent_specific', MAPPO on Hopper 3x1,
                                  # 3 seeds, 1M: 1943 vs 1602, overlapping CIs); normalize_state (ours): Humanoid's
                                  # 348-d state has entries spread up to 332 and the raw-state critic explains
                                  # nothing for 10 iterations; MAPPO, 3 seeds at 2M: 1397 vs 900 raw, evaluated
                                  # 1440 vs 940 (p = 0.02) (docs/results/README.md, Humanoid)
  n_envs: 8                       # ours
  n_steps: 512                    # ours
                                  # 16 copies x 256 steps (the same rollout; twice the starts): Hopper 2687 vs
                                  # 2899, Ant 1882 vs 2183 (5 seeds, paired p = 0.04 / 0.046), HARL's setting 2782
                                  # vs 2948 (10 seeds, p = 0.61) ("What was tried" item 32)
                                  # gae_lambda 0.9 (below): Hopper 2547 vs 2899, Ant 2096 vs 2183 (5 seeds; item 33)
  batch_size: 256                 # ours: joint transitions per minibatch
  n_epochs: 10                    # ours
  gamma: 0.99                     # ours
  gae_lambda: 0.95                # ours
  normalize: true                 # ours
  env_kwargs:
    agent_obsk: 1                 # Gymnasium-Robotics' default (FACMAC used 0)

MaMuJoCo-HumanoidStandup-9_8:
  <<: *mamujoco                   # n_timesteps 4e6: thesis; learning_rate 3e-4 and normalize_state as Humanoid
                                  # (the same 9|8 robot)

MaMuJoCo-Ant-4x2:
  <<: *mamujoco                   # n_timesteps 4e6: thesis
  learning_rate: !!float 3e-4     # ours: the thesis' 1e-3 oversteps on Ant (approximate KL 0.03-0.75 per
                                  # iteration, 21-33% of the samples clipped); 3 seeds at 1M, 3e-4 vs 1e-3: MAPPO
                                  # 1898 vs 1298, MA3PO 1597 vs 1344 (docs/results/README.md, Ant 4x2)
                                  # step_bonus 0.03 (reward shaping, not set): 1792 vs 1898, level (3 seeds)
                                  # gamma stays 0.99 here: 0.995 gave 1672 vs 1898 (3 seeds, lower on each)
                                  # 1e-3 with target_kl 0.02: 1383 vs 1898 (3 seeds, p = 0.02)
                                  # n_epochs 5: 1198, normalize_value: 1404 (seed 0 screens; the default's seed 0: 1732)
                                  # ent_coef 0.003: 1677 (evaluated 2438 against 1909), 0.01: -18 at 300k (seed 0
                                  # screens; item 24)
                                  # n_epochs 20 / clip_range 0.1 / 5e-4 / a critic of 128x128 / of 256x256: 1721 /
                                  # 1181 / 1762 / 1927 / 1582 (seed 0 screens; item 26)
                                  # max_grad_norm 10 / batch_size 64: 1935 / 1594 vs 2164 (seeds 0-1; item 27)
                                  # gae_lambda 0.97 / clip_range 0.3: 2123 / 1924 vs 2227 (seeds 0-1; item 28)
                                  # ent_coef 0.001: 2054 vs 2183 (5 seeds, p = 0.61; the std ends as without; item 29)
                                  # share_parameters False (one actor per agent): 2130 vs 2183 (5 seeds, p = 0.87; item 31)
  batch_size: 128                 # ours: twice the minibatches per epoch of the other MaMuJoCo tasks' 256. At 1M:
                                  # MAPPO 2049 vs 1865 (5 seeds, p = 0.16; evaluated 2503 vs 2260), MA3PO 1949 vs
                                  # 1597 (3 seeds, p = 0.048, every seed above every seed at 256) ("What was tried"
                                  # item 26). Until 2026-12-25 Ant ran with 256: add -params batch_size:256 to rerun
                                  # the older Ant results
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU, log_std_init=-0.5)"
                                  # net_arch, activation_fn: thesis; the raw state (normalize_state was level on Ant,
                                  # 1977 vs 1898, and on Walker2d, 1474 vs 1682; MAPPO, 3 seeds, 1M); net_arch=[128,
                                  # 128] gave 961 vs 1898 (3 seeds, p = 0.004); with learning_rate 1e-4 507,
                                  # net_arch=[64, 64] 1313 (seed 0 screens; the default's seed 0: 1732).
                                  # log_std_init -0.5 (ours; the initial std 0.61 instead of 1): with batch_size 128,
                                  # MAPPO 2183 vs 2049 (5 seeds, p = 0.27; 923 vs 238 at 300k), MA3PO 2506 vs 1949
                                  # (5 seeds vs 3, p = 0.19; 3721 to 1570) ("What was tried" item 27); ten seeds
                                  # each at it: MAPPO 2163, MA3PO 2423 (p = 0.21; item 28), fifteen MAPPO seeds 2162
                                  # (item 30); 0.37 (log_std_init -1) lower. Until 2026-12-25 Ant ran with the initial
                                  # std 1: add
                                  # -params "policy_kwargs:dict(net_arch=[64],activation_fn=nn.ReLU)" to rerun those

MaMuJoCo-Walker2d-2x3:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis
  learning_rate: !!float 1e-3     # thesis (alpha), with gamma 0.995 below. At gamma 0.99 3e-4 did better (1682 vs
                                  # 1259, 5 seeds; the approximate KL 0.02-2.3 per iteration with 1e-3), and the
                                  # YAML had 3e-4 until the gamma measurement below
  gamma: 0.995                    # ours, with learning_rate 1e-3: 5 seeds at 1M, 3184 +- 332 (3260, 2948, 3587, 2933,
                                  # 3193; every seed past 2500) vs 1682 with 3e-4 and gamma 0.99 (p = 0.004), vs 2076
                                  # with 3e-4 and 0.995 (p = 0.0005); lin_1e-3 with 0.995: 2732 (3 seeds). The walker
                                  # survives longer, as the hopper does (docs/results/README.md, "What was tried"
                                  # item 13). Before this, Walker2d ran with 3e-4 and 0.99: add
                                  # -params learning_rate:0.0003 gamma:0.99 to rerun the older Walker2d results
                                  # step_bonus is not set (reward shaping, see Hopper): step_bonus 0.03 gave 1851
                                  # with 3e-4 (level) and 2605 with learning_rate 1e-3 (+1347 vs 1e-3 alone, p = 0.02)
                                  # lr_target_kl 0.01 (not set, unlike Hopper): 3069 vs 3184 (5 seeds, p = 0.60; item 25)
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state (normalize_state was
                                  # level on Ant, 1977 vs 1898, and on Walker2d, 1474 vs 1682; MAPPO, 3 seeds, 1M)

MaMuJoCo-Hopper-3x1:
  <<: *mamujoco
  n_timesteps: !!float 1e6        # thesis
  learning_rate: !!float 1e-3     # thesis (alpha): 3e-4 was slower at 300k (708 vs 1124) and level at 1M (2084 vs
                                  # 1913, p = 0.60); one action per agent, the KL is 0.006-0.025 with 1e-3
                                  # step_bonus is not set: it is reward shaping, which the published MAPPO numbers
                                  # do not use; step_bonus: 0.03 gave 2936 vs 1913 at 1M (p = 0.002) and 1905 vs
                                  # 1125 at 300k, 5 seeds (docs/results/README.md, A survival bonus)
                                  # (0.05: 2534, not better; 0.03 with lin_1e-3: 2910 +- 146, level). lin_1e-3
                                  # without the bonus: 2291 vs 1913 (5 seeds, p = 0.19; eval 2878 vs 2090), kept
                                  # constant because the intrinsic-reward studies ran with it
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state (Hopper's is 11-d;
                                  # normalize_state was measured there only with ValueNorm, one seed: 690 vs 993).
                                  # With gamma 0.995, one option each (1M): normalize_value 2512 (5 seeds, eval 3326
                                  # vs 2996), layer_norm 1970, ortho_init=False 2465 (3 seeds) vs 2888: all off
                                  # net_arch=[64, 64]: 2847 vs 2888 (5 seeds, p = 0.84; eval 3383 vs 2996; 300k
                                  # 1525 vs 2066): not adopted (docs/results/README.md, "What was tried" item 19)
                                  # target_kl 0.02 (not set): 2838 vs 2888 (5 seeds, p = 0.78; item 21)
                                  # clip_range 0.1 (not set): 2039 vs 2899 (3 seeds, p = 0.23; item 26)
                                  # max_grad_norm 10 (not set; SB3's 0.5 clips every step on Ant): 3021 vs 2899 (5
                                  # seeds, p = 0.43; fewer falls), on seeds 5-9 2762 vs 2992, ten seeds each 2892 vs
                                  # 2945 (p = 0.64; item 29); MA3PO 2477 vs 2716 (5 seeds, p = 0.56; no
                                  # fewer falls), HARL's setting 2419 vs 3292 (3 seeds, p = 0.15), Walker2d 2879 vs
                                  # 3265, Ant lower ("What was tried" items 27, 28);
                                  # batch_size 128: 2208 vs 2899 (3 seeds) ("What was tried" item 27)
                                  # log_std_init -0.5 (Ant's): 2730 vs 2899 (5 seeds, p = 0.44; 300k 1402 vs 2102);
                                  # clip_range 0.3 / gae_lambda 0.97 / n_epochs 5: 2450 / 2685 / 2831 vs 2930
                                  # (seeds 0-2; item 29)
                                  # share_parameters False (one actor per agent, HARL's): 2798 vs 2899 (5 seeds,
                                  # p = 0.59; item 31)
  gamma: 0.995                    # ours: 5 seeds at 1M, 2888 vs 1913 with 0.99 (p = 0.004, every seed above every
                                  # seed), 300k 2066 vs 1125; 0.999 was lower (1303, 3 seeds). The hopper survives
                                  # longer, as with step_bonus, without changing the reward (docs/results/README.md,
                                  # "What was tried" item 13); lin_1e-3 on top: 2636 (5 seeds), not better. Before
                                  # commit d098dcc (2026-12-24) Hopper ran with 0.99: add -params gamma:0.99 to rerun
                                  # the older Hopper results as they were
  lr_target_kl: 0.01              # ours: alpha /1.5 after a phase of KL > 0.02, x1.5 back up to 1e-3 under 0.005. In
                                  # HARL's setting (observe_state) 2874 +- 845 (5 seeds; 3292 on seeds 0-2; ten seeds
                                  # 2948, item 30) vs 2329 (3 seeds) at 2M, p = 0.53, evaluated 3471 vs 2680; seeds 7
                                  # and 9 of ten still break (their falls begin before the phase of large KL, and
                                  # target_kl 0.02 on top is level, 3035; item 30); dense, 2899 vs 2888
                                  # (5 seeds; it acts only after 900k, on 2 seeds) ("What was tried" item 25). Hopper's
                                  # results before item 25 ran without it: -params lr_target_kl:None reruns them

MaMuJoCo-HalfCheetah-6x1:
  <<: *mamujoco                   # not a thesis task: FACMAC's, MAPPO's and HARL's MaMuJoCo benchmark, 6 agents of
                                  # one joint each; episodes never terminate (1000 steps), so a per-step bonus
                                  # cannot pay here (docs/results/README.md, HalfCheetah)
  n_timesteps: !!float 1e6        # ours: the Hopper and Walker2d budget
  learning_rate: !!float 1e-3     # thesis (its MaMuJoCo alpha), as Hopper's, another robot of one action per agent;
                                  # not tuned on HalfCheetah
  policy_kwargs: "dict(net_arch=[64], activation_fn=nn.ReLU)"  # thesis; the raw state, as Hopper and Walker2d
