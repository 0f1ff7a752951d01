"""Continuous predator-prey (``PredatorPrey-3a``): the FACMAC paper's ``continuous_pred_prey_3a`` on mpe2's MPE world.

Three predators chase one prey around two landmarks on a 2-D plane (de Witt et al. 2020; the scenario
file ``continuous_pred_prey_3a.py`` of ``oxwhirl/facmac``), as ``docs/algorithm.md`` (§Predator-prey) fixes it:

- predators: size 0.075, accel 3.0, max speed 1.0; action ``Box(-1, 1, (2,))``, the force is
  ``accel * clip(action, -1, 1)`` (FACMAC's continuous MPE actions);
- prey: size 0.05, accel 4.0, max speed 1.3, driven by a heuristic: it samples ``n_prey_samples`` points
  uniformly in the unit disc around itself, drops those whose straight path (checked at 5 evenly spaced
  waypoints) runs into a predator, and heads for the best remaining point — the one farthest from its
  closest predator (``score_function="min"``, as FACMAC's predator-prey config sets it), or with the largest
  summed distance to all predators (``"sum"``, the fallback of FACMAC's scenario file) — and stays put if
  every point is blocked;
- landmarks: 2, size 0.2, immovable, collide with everything;
- reward: every predator gets +10 for every predator–prey collision, so the team shares one reward;
- observation per predator (16 values for 3 predators): own velocity, own position, relative positions of
  the landmarks, of the other predators and of the prey, and the prey's velocity; anything farther than
  ``view_radius`` (1.5) reads as zeros (``None`` sees everything);
- global state: all predators' observations concatenated;
- episodes last ``max_cycles`` (25) steps and end by truncation.

Where FACMAC's code and our specification differ: FACMAC's prey checks only the end point of each move for
``"min"`` (5 waypoints for ``"sum"``); here both check the path (``docs/algorithm.md``). FACMAC's scripted prey
bypasses the accel scaling that policy agents get: its force is the sampled displacement itself (at most
1), so with damping 0.25 it tops out at ~0.4 speed against the predators' 1.0 — the thesis' text calls it
"faster", but its experiments ran this code. The default follows the code (the published results and
the baselines' hyperparameters come from it); ``scale_prey_force=True`` multiplies the prey's force by
its accel 4.0, which makes it the faster one (speed 1.3) and the task far harder: MAPPO learned nothing
in 500k steps there (team return ~0.5, as random), while with the default it goes from ~1.0 (random)
to ~4 within 50k steps. Physics are mpe2's ``World.step`` (position update before the velocity update).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from mpe2._mpe_utils.core import Action, Agent, Landmark, World
from pettingzoo.utils.env import ParallelEnv

from sb3_ma3po.common.utils import check_bool, check_number, check_positive_integer, is_integer

COLLISION_REWARD = 10.0
N_WAYPOINTS = 5


class PredatorPreyEnv(ParallelEnv):
    """FACMAC's continuous predator-prey as a PettingZoo ``ParallelEnv``; only the predators are agents.

    :param n_predators: number of predators (3 in ``PredatorPrey-3a``)
    :param n_landmarks: number of landmarks
    :param view_radius: how far a predator sees other entities; ``None`` for full observability
    :param score_function: how the prey ranks reachable points: ``"min"`` (distance to its closest
        predator) or ``"sum"`` (summed distance to all predators)
    :param max_cycles: episode length in steps (a truncation)
    :param n_prey_samples: points the prey samples per step
    :param scale_prey_force: multiply the prey's move by its accel 4.0 (``False``: FACMAC's code)
    :param render_mode: ``None`` or ``"rgb_array"``
    """

    metadata = {"name": "PredatorPrey", "render_modes": ["rgb_array"], "render_fps": 10, "is_parallelizable": True}  # noqa: RUF012

    def __init__(
        self,
        n_predators: int = 3,
        n_landmarks: int = 2,
        view_radius: float | None = 1.5,
        score_function: str = "min",
        max_cycles: int = 25,
        n_prey_samples: int = 100,
        scale_prey_force: bool = False,
        render_mode: str | None = None,
    ) -> None:
        view_radius = check_number("view_radius (None: full observability)", view_radius, 0, finite=False, none=True)
        if score_function not in ("min", "sum"):
            raise ValueError(f"score_function must be 'min' or 'sum', got {score_function!r}.")
        n_predators = check_positive_integer("n_predators", n_predators)
        if not is_integer(n_landmarks) or n_landmarks < 0:
            raise ValueError(f"n_landmarks must be an integer >= 0, got {n_landmarks!r}.")
        max_cycles = check_positive_integer("max_cycles", max_cycles, "steps per episode")
        n_prey_samples = check_positive_integer("n_prey_samples", n_prey_samples)
        scale_prey_force = check_bool("scale_prey_force", scale_prey_force)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}.")
        self.view_radius = view_radius
        self.score_function = score_function
        self.max_cycles = max_cycles
        self.n_prey_samples = n_prey_samples
        self.render_mode = render_mode

        world = World()
        world.dim_c = 2
        predators = [Agent() for _ in range(n_predators)]
        for i, predator in enumerate(predators):
            predator.name = f"predator_{i}"
            predator.collide, predator.silent = True, True
            predator.size, predator.accel, predator.max_speed = 0.075, 3.0, 1.0
            predator.color = np.array([0.85, 0.35, 0.35])
        prey = Agent()
        prey.name = "prey"
        prey.collide, prey.silent = True, True
        prey.size, prey.accel, prey.max_speed = 0.05, 4.0, 1.3
        self.prey_force_scale = prey.accel if scale_prey_force else 1.0
        prey.color = np.array([0.35, 0.85, 0.35])
        prey.action_callback = self._prey_action
        landmarks = [Landmark() for _ in range(n_landmarks)]
        for i, landmark in enumerate(landmarks):
            landmark.name = f"landmark_{i}"
            landmark.collide, landmark.movable = True, False
            landmark.size = 0.2
            landmark.color = np.array([0.25, 0.25, 0.25])
        world.agents = [*predators, prey]
        world.landmarks = landmarks
        self.world = world
        self._predators = predators
        self._prey = prey

        self.possible_agents = [p.name for p in predators]
        self.agents = self.possible_agents[:]
        obs_dim = 4 + 2 * n_landmarks + 2 * n_predators + 2
        self._observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, shape=(world.dim_p,), dtype=np.float32)
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(n_predators * obs_dim,), dtype=np.float32)
        self.np_random, _ = seeding.np_random(None)
        self._steps = 0
        self._place_entities()
        self._observations = self._observe()

    # --- spaces -------------------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space

    # --- the prey's heuristic -----------------------------------------------------------------------
    def _prey_action(self, prey: Agent, world: World) -> Action:
        """FACMAC's prey policy: the best reachable point of ``n_prey_samples`` in the unit disc."""
        n = self.n_prey_samples
        length = np.sqrt(self.np_random.uniform(0.0, 1.0, n))
        angle = np.pi * self.np_random.uniform(0.0, 2.0, n)
        moves = length[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)  # (n, 2)
        predator_pos = np.array([p.state.p_pos for p in self._predators])  # (m, 2)
        fractions = np.arange(1, N_WAYPOINTS + 1) / N_WAYPOINTS
        waypoints = prey.state.p_pos + fractions[:, None, None] * moves[None]  # (5, n, 2)
        dist_to_predators = np.linalg.norm(waypoints[:, :, None, :] - predator_pos[None, None], axis=-1)  # (5, n, m)
        min_dist = np.array([p.size + prey.size for p in self._predators])
        blocked = (dist_to_predators < min_dist).any(axis=(0, 2))
        end_dist = dist_to_predators[-1]  # (n, m)
        if self.score_function == "min":
            closest = int(np.argmin(np.linalg.norm(predator_pos - prey.state.p_pos, axis=1)))
            scores = end_dist[:, closest]
        else:
            scores = end_dist.sum(axis=1)
        scores = np.where(blocked, -np.inf, scores)
        action = Action()
        best = int(np.argmax(scores))
        move = moves[best] if np.isfinite(scores[best]) else np.zeros(2)  # everything blocked: stay
        action.u = move * self.prey_force_scale
        action.c = np.zeros(world.dim_c)
        return action

    # --- dynamics -----------------------------------------------------------------------------------
    def _place_entities(self) -> None:
        for agent in self.world.agents:
            agent.state.p_pos = self.np_random.uniform(-1.0, 1.0, self.world.dim_p)
            agent.state.p_vel = np.zeros(self.world.dim_p)
            agent.state.c = np.zeros(self.world.dim_c)
            agent.action.u = np.zeros(self.world.dim_p)
            agent.action.c = np.zeros(self.world.dim_c)
        for landmark in self.world.landmarks:
            landmark.state.p_pos = self.np_random.uniform(-0.9, 0.9, self.world.dim_p)
            landmark.state.p_vel = np.zeros(self.world.dim_p)

    def n_collisions(self) -> int:
        """Predators currently touching the prey."""
        prey = self._prey
        return sum(bool(np.linalg.norm(p.state.p_pos - prey.state.p_pos) < p.size + prey.size) for p in self._predators)

    def _observe(self) -> dict[str, np.ndarray]:
        agent_pos = np.array([a.state.p_pos for a in self.world.agents])  # predators, then the prey
        landmark_pos = np.array([lm.state.p_pos for lm in self.world.landmarks]).reshape(-1, 2)
        prey_vel = self._prey.state.p_vel
        radius = np.inf if self.view_radius is None else self.view_radius
        observations = {}
        for i, predator in enumerate(self._predators):
            own = agent_pos[i]
            rel_landmarks = landmark_pos - own
            rel_landmarks[np.linalg.norm(rel_landmarks, axis=1) > radius] = 0.0
            rel_agents = np.delete(agent_pos, i, axis=0) - own
            visible = np.linalg.norm(rel_agents, axis=1) <= radius
            rel_agents[~visible] = 0.0
            observations[predator.name] = np.concatenate(
                [predator.state.p_vel, own, rel_landmarks.ravel(), rel_agents.ravel(), prey_vel * visible[-1]]
            ).astype(np.float32)
        return observations

    def state(self) -> np.ndarray:
        """All predators' observations concatenated (the world only changes in ``reset`` and ``step``)."""
        return np.concatenate(list(self._observations.values()))

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self._place_entities()
        self._steps = 0
        self.agents = self.possible_agents[:]
        self._observations = self._observe()
        return self._observations, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        for predator in self._predators:
            action = np.clip(np.asarray(actions[predator.name], dtype=np.float64), -1.0, 1.0)
            predator.action.u = action * predator.accel
            predator.action.c = np.zeros(self.world.dim_c)
        self.world.step()
        self._steps += 1
        collisions = self.n_collisions()
        reward = COLLISION_REWARD * collisions
        truncated = self._steps >= self.max_cycles
        names = self.possible_agents
        observations = self._observations = self._observe()
        rewards = dict.fromkeys(names, reward)
        terminations = dict.fromkeys(names, False)
        truncations = dict.fromkeys(names, truncated)
        infos = {a: {"collisions": collisions} for a in names}
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # --- rendering ----------------------------------------------------------------------------------
    def render(self, size: int = 400) -> np.ndarray | None:
        """An ``(size, size, 3)`` uint8 picture: predators red, prey green, landmarks grey."""
        if self.render_mode != "rgb_array":
            return None
        entities = [*self.world.landmarks, *self.world.agents]
        positions = np.array([e.state.p_pos for e in entities])
        cam_range = max(1.0, float(np.abs(positions).max()) + 0.25)  # room for the largest entity (0.2)
        pixels = (np.arange(size) + 0.5) / size * 2 * cam_range - cam_range
        xs, ys = np.meshgrid(pixels, -pixels)  # y up
        image = np.full((size, size, 3), 255, dtype=np.uint8)
        for entity, (x, y) in zip(entities, positions):
            inside = (xs - x) ** 2 + (ys - y) ** 2 <= entity.size**2
            image[inside] = (np.asarray(entity.color) * 255).astype(np.uint8)
        return image

    def close(self) -> None:
        pass
