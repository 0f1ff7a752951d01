"""The env layer: cooperative PettingZoo parallel envs as one SB3 ``VecEnv`` with a row per (env copy, agent).

- :mod:`~sb3_ma3po.common.vec_env.multi_agent_vec_env`: :class:`MultiAgentVecEnv`, :func:`make_ma_vec_env`,
  :func:`find_ma_vec_env` — what users build and what the algorithms read (global states, masks, team rewards);
- :mod:`~sb3_ma3po.common.vec_env.parallel_env_copies`: the per-copy pass that steps the envs, with the fixes
  a centralised critic needs (terminal states, time limits, per-agent infos, team episodes, black death);
- :mod:`~sb3_ma3po.common.vec_env.padding`: the only place that knows padded dimensions;
- :mod:`~sb3_ma3po.common.vec_env.indexing`: the only place that knows the row ↔ (copy, agent) layout.
"""

from sb3_ma3po.common.vec_env.multi_agent_vec_env import MultiAgentVecEnv, find_ma_vec_env, make_ma_vec_env

__all__ = ["MultiAgentVecEnv", "find_ma_vec_env", "make_ma_vec_env"]
