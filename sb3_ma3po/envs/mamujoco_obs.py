"""MaMuJoCo observations as one gather per step, bit-identical to Gymnasium-Robotics' ``obsk.build_obs``.

Gymnasium-Robotics builds every agent's observation in Python on every step: ``build_obs`` walks the
agent's nodes at each graph distance ``k <= agent_obsk``, each of that depth's categories, each body of a
node, and calls the nodes' ``extra_obs`` / ``body_fn`` callables (most of them ``np.clip`` of one or two
numbers). :class:`ObservationBuilder` does that walk once, when the env is built, and turns it into

- a *source buffer* per step: the float fields of ``MjData`` the observations read (``qpos``, ``qvel``,
  ``cfrc_ext``, …), copied whole into one float64 buffer by one ``np.concatenate``, plus one copy of a
  field per clip range some item applies to it (one ``clip`` call on the whole field, the same ufunc
  ``np.clip`` uses), plus the output of the few callables that are not a gather (Reacher's ``sin``/``cos``);
- one ``take`` of every agent's observation from that buffer with a precomputed index, cut into the
  agents' slices.

How the walk becomes indices. The walk itself mirrors ``build_obs`` line by line (categories per depth,
``extra_obs`` before the built-in categories, bodies deduplicated per category, local part then global
part). What each piece reads is found by *probing*: every piece (``data.qvel[i]``, a body's row, an
``extra_obs`` callable, a ``body_fn``) is called on stand-ins for ``MjData`` whose float fields hold
distinct code values (which entry is read), ``+inf`` (the upper clip bound, ``+inf`` if none) and ``-inf``
(the lower one). A piece whose output is not a clipped gather of single entries (``sin``, differences of
positions, anything that raises on a stand-in) is *opaque*: it is called on the real data every step and
its output joins the buffer, which is exact by construction. Every classification is then checked
against the piece itself on random stand-ins (with zeros of both signs, the clip bounds, infinities and
NaNs among the values, compared bit for bit), and the whole plan against ``build_obs`` itself on those
stand-ins and on the env's real data; a piece that disagrees becomes opaque, and an env whose
observations ``build_obs`` would not return as a flat float64 vector (e.g. a callable returning a 2-D
array) gets no builder: :class:`ObservationBuilder` raises :class:`Inexpressible` and the env keeps
Gymnasium-Robotics' own path.

Assumptions (true of every scenario Gymnasium-Robotics ships, checked by ``tests/test_envs.py`` in lockstep
with the stock env): the ``extra_obs`` / ``body_fn`` callables are pure functions of the data (no state, no
randomness), and the env's ``data`` fields are arrays whose memory stays in place (``MjData`` does).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np

try:  # the ufunc np.clip dispatches to when both bounds are given, without np.clip's ~2 µs of Python
    from numpy._core.umath import clip as _clip  # type: ignore[attr-defined]  # a ufunc numpy's stubs omit
except ImportError:  # pragma: no cover - numpy < 2
    try:
        from numpy.core.umath import clip as _clip  # type: ignore[no-redef]  # numpy < 2's path of the same ufunc
    except ImportError:
        _clip = np.clip

_BODY_CATEGORIES = ("cvel", "cinert", "cfrc_ext")
_CODE_SCALE = 2.0**-24  # code of buffer position g: ±(g + 1) · 2^-24, exact, distinct, far inside any clip range
_N_RANDOM_PROBES = 6


class Inexpressible(Exception):
    """``build_obs``' output for this env is not something a gather into a flat float64 vector reproduces."""


class _Unsupported(Exception):
    """A piece touched something the probing stand-in does not model (the piece becomes opaque)."""


# --- what build_obs appends --------------------------------------------------------------------------
_REAL_TYPES = (float, int, np.floating, np.integer, np.bool_)


def _extended(items: Any, label: str) -> np.ndarray:
    """What ``obs_lst.extend(items if isinstance(items, list) else [items])`` adds to ``build_obs``' list.

    :param items: a piece's value as ``build_obs`` has it (a list from ``tolist()`` or a single value)
    :param label: the piece (for the message)
    :return: those elements as a 1-D float64 array
    :raises Inexpressible: if an element is not a real number (``build_obs`` would build a nested or
        object array)
    """
    flat = items if isinstance(items, list) else [items]
    if not all(isinstance(x, _REAL_TYPES) for x in flat):
        try:
            what = f"an array of shape {np.shape(items)}"
        except ValueError:
            what = "a ragged list"
        raise Inexpressible(f"{label} gives build_obs {what}, not numbers")
    return np.array(flat, dtype=np.float64)


class _Piece:
    """One call of ``build_obs``' walk: ``produce(data)`` is exactly what it appends for ``data``.

    :param produce: ``data -> 1-D float64`` array
    :param label: where it comes from (for messages)
    :param key: identifies what the piece computes (the callable and its arguments)
    """

    def __init__(self, produce: Callable[[Any], np.ndarray], label: str, key: tuple) -> None:
        self.produce = produce
        self.label = label
        self.key = key  # pieces with equal keys compute the same thing (one slot when computed every step)
        self.sources: list[tuple[int, float, float]] | None = None  # (probe position, lo, hi) per element
        self.length = 0


def _entry_piece(field: str, ids: Any, label: str) -> _Piece:
    """``obs_lst.extend([data.<field>[ids]])`` (``qpos``, ``qvel``, ``qfrc_actuator`` of a node)."""
    if isinstance(ids, bool) or not isinstance(ids, (int, np.integer)):
        raise Inexpressible(f"{label}: index {ids!r} is not an integer, so build_obs appends an array")
    return _Piece(lambda data: _extended([getattr(data, field)[ids]], label), label, ("entry", field, int(ids)))


def _callable_piece(fn: Callable[[Any], Any], label: str) -> _Piece:
    """``obs_lst.extend(...)`` of ``fn(data).tolist()`` (a node's ``extra_obs[category]``)."""
    return _Piece(lambda data: _extended(fn(data).tolist(), label), label, ("callable", fn))


def _body_piece(category: str, body: int, body_fn: Callable[[int, list], Any] | None, label: str) -> _Piece:
    """A body's row of ``data.<category>``, through the node's ``body_fn`` if it has one."""
    key = ("body", category, body, body_fn)
    if body_fn is None:
        return _Piece(lambda data: _extended(getattr(data, category)[body].tolist(), label), label, key)
    return _Piece(lambda data: _extended(body_fn(body, getattr(data, category)[body].tolist()), label), label, key)


def agent_pieces(
    k_dict: dict[int, list[Any]],
    local_categories: Sequence[Sequence[str]],
    global_nodes: Sequence[Any],
    global_categories: Sequence[str],
) -> list[_Piece]:
    """The pieces ``build_obs`` appends for one agent, in its order (its walk, without the data).

    :param k_dict: the agent's nodes by graph distance (``env.k_dicts[agent_id]``)
    :param local_categories: the categories observed at each distance (``env.local_categories``)
    :param global_nodes: the scenario's global nodes (``env.mujoco_globals``)
    :param global_categories: the categories observed of them (``env.global_categories``)
    :return: one piece per call of the walk
    """
    pieces: list[_Piece] = []
    seen: dict[str, set] = {}
    for k in sorted(k_dict):
        for node in k_dict[k]:
            for category in local_categories[k]:
                label = f"{node.label}.{category} (depth {k})"
                if category in node.extra_obs:
                    pieces.append(_callable_piece(node.extra_obs[category], label))
                elif category == "qvel":
                    pieces.append(_entry_piece("qvel", node.qvel_ids, label))
                elif category == "qpos":
                    pieces.append(_entry_piece("qpos", node.qpos_ids, label))
                elif category == "qfrc_actuator":
                    pieces.append(_entry_piece("qfrc_actuator", node.qvel_ids, label))
                elif category in _BODY_CATEGORIES:
                    done = seen.setdefault(category, set())
                    for body in node.bodies:
                        if body not in done:
                            pieces.append(_body_piece(category, body, node.body_fn, f"{label} body {body}"))
                            done.add(body)
    seen = {}
    for category in global_categories:
        for node in global_nodes:
            label = f"global {node.label}.{category}"
            if category in node.extra_obs:
                pieces.append(_callable_piece(node.extra_obs[category], label))
            elif category in ("qvel", "qpos"):
                pieces.append(_entry_piece(category, getattr(node, f"{category}_ids"), label))
            elif category == "qfrc_actuator":
                pieces.append(_entry_piece("qfrc_actuator", node.qvel_ids, label))
            else:
                done = seen.setdefault(category, set())
                for body in node.bodies:
                    if body not in done:
                        pieces.append(_body_piece(category, body, node.body_fn, f"{label} body {body}"))
                        done.add(body)
    return pieces


# --- probing stand-ins for MjData --------------------------------------------------------------------
class _Layout:
    """The float fields of the real data that pieces read, each at an offset of one probe position space.

    :param data: the env's real ``MjData`` (only shapes are read)
    """

    def __init__(self, data: Any) -> None:
        self._data = data
        self.fields: dict[str, tuple[int, tuple[int, ...]]] = {}
        self.size = 0

    def field(self, name: str) -> tuple[int, tuple[int, ...]]:
        """Offset and shape of field ``name``, registered on first use.

        :raises _Unsupported: if ``name`` is not a float array (or float) of the real data
        """
        if name not in self.fields:
            if name.startswith("_"):
                raise _Unsupported(name)
            try:
                real = getattr(self._data, name)
            except AttributeError as error:
                raise _Unsupported(name) from error
            if isinstance(real, np.ndarray):
                if real.dtype.kind != "f":
                    raise _Unsupported(f"{name} has dtype {real.dtype}")
            elif not isinstance(real, float):
                raise _Unsupported(f"{name} is {type(real).__name__}")
            shape = np.shape(real)
            self.fields[name] = (self.size, shape)
            self.size += math.prod(shape)
        return self.fields[name]

    def position(self, value: float) -> int | None:
        """The probe position whose code is exactly ``value``, or ``None``."""
        if not math.isfinite(value) or value == 0.0:
            return None
        g = round(abs(value) / _CODE_SCALE) - 1
        if 0 <= g < self.size and _code(g) == value:
            return g
        return None

    def locate(self, g: int) -> tuple[str, int]:
        """The field and flat index of probe position ``g``."""
        for name, (offset, shape) in self.fields.items():
            if offset <= g < offset + math.prod(shape):
                return name, g - offset
        raise IndexError(g)


def _code(g: int) -> float:
    return (-1.0 if g % 2 else 1.0) * (g + 1) * _CODE_SCALE


def _codes(offset: int, size: int) -> np.ndarray:
    g = np.arange(offset, offset + size)
    return np.where(g % 2 == 1, -1.0, 1.0) * (g + 1) * _CODE_SCALE


class _Probe:
    """Stands in for ``MjData``: every float field a piece reads holds ``fill(offset, size)``.

    :param layout: the shared field layout
    :param fill: values of the probe positions ``offset .. offset + size - 1``
    """

    def __init__(self, layout: _Layout, fill: Callable[[int, int], np.ndarray]) -> None:
        self._layout = layout
        self._fill = fill
        self._arrays: dict[str, Any] = {}

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        arrays = self.__dict__["_arrays"]
        if name not in arrays:
            offset, shape = self._layout.field(name)
            values = self._fill(offset, math.prod(shape)).reshape(shape)
            arrays[name] = values if shape else values[()]
        return arrays[name]

    def body(self, key: int | str) -> _ProbeRow:
        """Like ``MjData.body(name)``: the fields of one body (its row of each per-body field)."""
        return _ProbeRow(self, self._layout._data.body(key).id)


class _ProbeRow:
    """Like ``MjData.body(name)`` on a :class:`_Probe`: ``.xpos`` is row ``id`` of the probe's ``xpos``."""

    def __init__(self, probe: _Probe, row: int) -> None:
        self._probe = probe
        self.id = row

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._probe, name)[self.id]


def _constant_fill(value: float) -> Callable[[int, int], np.ndarray]:
    return lambda offset, size: np.full(size, value)


def _random_fill(seed: int, specials: np.ndarray) -> Callable[[int, int], np.ndarray]:
    """Random values of many magnitudes with special values (±0, clip bounds, ±inf, NaN) mixed in."""

    def fill(offset: int, size: int) -> np.ndarray:
        rng = np.random.default_rng([seed, offset])
        scales = rng.choice([1e-3, 0.3, 3.0, 30.0, 3e3], size=size)
        values = rng.standard_normal(size) * scales
        special = rng.random(size) < 0.25
        values[special] = rng.choice(specials, size=int(special.sum()))
        return values

    return fill


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(_bits(a), _bits(b)))


def _classify(piece: _Piece, codes: _Probe, highs: _Probe, lows: _Probe) -> list[tuple[int, float, float]] | None:
    """``[(probe position, lo, hi)]`` if every element of ``piece`` reads like ``clip(entry, lo, hi)``, else ``None``."""
    try:
        code_out = piece.produce(codes)
        high_out = piece.produce(highs)
        low_out = piece.produce(lows)
    except Exception:
        return None
    if not (code_out.shape == high_out.shape == low_out.shape):
        return None
    sources = []
    for value, hi, lo in zip(code_out.tolist(), high_out.tolist(), low_out.tolist()):
        g = codes._layout.position(value)
        if g is None or math.isnan(hi) or math.isnan(lo):
            return None
        sources.append((g, lo, hi))
    return sources


# --- the builder -------------------------------------------------------------------------------------
class ObservationBuilder:
    """Every agent's observation of one ``MultiAgentMujocoEnv`` as one gather per step.

    :param env: a Gymnasium-Robotics ``MultiAgentMujocoEnv`` with ``agent_obsk`` not ``None`` (its graph,
        categories and single-agent env are read; nothing of it is changed)
    :raises Inexpressible: if ``build_obs``' output for this env is not a flat float64 vector of gathered
        or computed pieces (use the stock path then)
    """

    def __init__(self, env: Any) -> None:
        if env.agent_obsk is None:
            raise Inexpressible("agent_obsk=None: the single agent observes the single-agent env's observation")
        self._mujoco_env = env.single_agent_env.unwrapped
        data = self._mujoco_env.data
        self.agents: list[str] = list(env.possible_agents)
        self._agent_pieces = [
            agent_pieces(env.k_dicts[i], env.local_categories, env.mujoco_globals, env.global_categories)
            for i in range(len(self.agents))
        ]
        self._layout = _Layout(data)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the probes' infinities and NaNs (e.g. Reacher's sin of inf)
            self._plan(env, data)

    def _plan(self, env: Any, data: Any) -> None:
        """Classify every piece, compile the plan, make disagreeing pieces opaque, check it all against build_obs."""
        pieces = [piece for agent in self._agent_pieces for piece in agent]
        layout = self._layout
        codes, highs, lows = (
            _Probe(layout, _codes),
            _Probe(layout, _constant_fill(np.inf)),
            _Probe(layout, _constant_fill(-np.inf)),
        )
        for piece in pieces:
            piece.sources = _classify(piece, codes, highs, lows)
            piece.length = len(piece.produce(data))  # raises Inexpressible for build_obs' non-flat outputs
            if piece.sources is not None and len(piece.sources) != piece.length:
                piece.sources = None
        bounds = {b for piece in pieces for _, lo, hi in piece.sources or () for b in (lo, hi) if math.isfinite(b)}
        specials = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, *bounds, *(-b for b in bounds)])
        probes = [_Probe(layout, _random_fill(seed, specials)) for seed in range(_N_RANDOM_PROBES)]
        for _ in range(len(pieces) + 1):  # each round makes at least one more piece opaque, or ends
            self._compile(data)
            wrong = self._disagreeing_pieces(probes)
            if not wrong:
                break
            for piece in wrong:
                piece.sources = None
        self._check_against_build_obs(env, probes)

    # --- compiling the plan ------------------------------------------------------------------------
    def _compile(self, data: Any) -> None:
        """Lay out the source buffer and the gather index from the pieces' classifications."""
        raw: dict[str, int] = {}  # field -> offset in the raw part
        clipped: dict[tuple[str, bytes, bytes], int] = {}  # (field, lo, hi) -> offset in the clipped part
        opaque: list[tuple[_Piece, int]] = []
        opaque_slot: dict[tuple, int] = {}  # piece key -> its slot in ``opaque``
        raw_size = clipped_size = opaque_size = 0
        entries: list[list[tuple[str, Any, int]]] = []  # per piece: ("raw"|"clip"|"opaque", key, index)
        for piece in (p for agent in self._agent_pieces for p in agent):
            if piece.sources is None:
                if piece.key not in opaque_slot or opaque[opaque_slot[piece.key]][0].length != piece.length:
                    opaque_slot[piece.key] = len(opaque)
                    opaque.append((piece, opaque_size))
                    opaque_size += piece.length
                entries.append([("opaque", opaque_slot[piece.key], i) for i in range(piece.length)])
                continue
            piece_entries: list[tuple[str, Any, int]] = []
            for g, lo, hi in piece.sources:
                field, index = self._layout.locate(g)
                size = math.prod(self._layout.fields[field][1])
                if lo == -math.inf and hi == math.inf:
                    if field not in raw:
                        raw[field] = raw_size
                        raw_size += size
                    piece_entries.append(("raw", field, index))
                else:
                    key = (field, np.float64(lo).tobytes(), np.float64(hi).tobytes())
                    if key not in clipped:
                        clipped[key] = clipped_size
                        clipped_size += size
                    piece_entries.append(("clip", key, index))
            entries.append(piece_entries)
        clip_base, opaque_base = raw_size, raw_size + clipped_size
        gather_index: list[int] = []
        for piece_entries in entries:
            for kind, entry_key, i in piece_entries:
                if kind == "raw":
                    gather_index.append(raw[entry_key] + i)
                elif kind == "clip":
                    gather_index.append(clip_base + clipped[entry_key] + i)
                else:
                    gather_index.append(opaque_base + opaque[entry_key][1] + i)
        self._raw_fields = list(raw)
        self._clipped = [
            (field, float(np.frombuffer(lo)[0]), float(np.frombuffer(hi)[0]), clip_base + offset)
            for (field, lo, hi), offset in clipped.items()
        ]
        self._opaque = [(piece, opaque_base + offset) for piece, offset in opaque]
        # one more entry at the end, always 0.0: what observe_rows gathers into padded entries
        self._buffer = np.zeros(opaque_base + opaque_size + 1, dtype=np.float64)
        self._zero_slot = opaque_base + opaque_size
        self._row_indices: dict[int, np.ndarray] = {}
        self._index = np.array(gather_index, dtype=np.intp)
        bounds = np.cumsum([0, *(sum(p.length for p in agent) for agent in self._agent_pieces)])
        self._slices = [(agent, int(a), int(b)) for agent, a, b in zip(self.agents, bounds[:-1], bounds[1:])]
        self._bind(data)

    def _bind(self, data: Any) -> None:
        """Cache views of the real data's fields (their memory stays in place for the life of ``data``)."""
        self._data = data
        views = [self._view(data, field) for field in self._raw_fields]
        if all(v is not None for v in views) and views:
            self._raw_views: tuple[np.ndarray, ...] | None = tuple(cast("list[np.ndarray]", views))
        else:
            self._raw_views = None
        self._raw_out = self._buffer[: sum(math.prod(self._layout.fields[f][1]) for f in self._raw_fields)]
        self._clip_views = []
        for field, lo, hi, offset in self._clipped:
            size = math.prod(self._layout.fields[field][1])
            self._clip_views.append((self._view(data, field), field, lo, hi, self._buffer[offset : offset + size]))
        self._opaque_outs = [(piece, self._buffer[offset : offset + piece.length]) for piece, offset in self._opaque]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_data"] = None  # views of the data's memory do not survive a copy: rebind on first use
        return state

    @staticmethod
    def _view(data: Any, field: str) -> np.ndarray | None:
        """A flat view of ``data.<field>`` that stays valid, or ``None`` if the field must be read each step."""
        first, second = getattr(data, field), getattr(data, field)
        if isinstance(first, np.ndarray) and np.shares_memory(first, second):
            flat = first.reshape(-1)
            if np.shares_memory(flat, first):
                return flat
        return None

    # --- filling the buffer ------------------------------------------------------------------------
    def _fill(self, data: Any) -> np.ndarray:
        """The source buffer for ``data`` (the real data through cached views, or a probe)."""
        buffer = self._buffer
        if data is self._data:
            if self._raw_views is not None:
                np.concatenate(self._raw_views, out=self._raw_out)
            elif self._raw_fields:
                np.concatenate([np.reshape(getattr(data, f), -1) for f in self._raw_fields], out=self._raw_out)
            for view, field, lo, hi, out in self._clip_views:
                _clip(np.reshape(getattr(data, field), -1) if view is None else view, lo, hi, out=out)
        else:
            if self._raw_fields:
                np.concatenate([np.reshape(getattr(data, f), -1) for f in self._raw_fields], out=self._raw_out)
            for _, field, lo, hi, out in self._clip_views:
                _clip(np.reshape(getattr(data, field), -1), lo, hi, out=out)
        for piece, out in self._opaque_outs:
            values = piece.produce(data)
            if values.shape != out.shape:
                raise Inexpressible(
                    f"{piece.label} returned {values.size} values, it returned {out.size} when the env was built"
                )
            out[:] = values
        return buffer

    def observe(self) -> dict[str, np.ndarray]:
        """Every agent's observation of the env's current data (what ``build_obs`` returns, bit for bit).

        :return: agent name -> float64 observation (slices of one fresh array)
        """
        data = self._mujoco_env.data
        if data is not self._data:
            self._bind(data)
        flat = self._fill(data).take(self._index)
        return {agent: flat[a:b] for agent, a, b in self._slices}

    def observe_rows(self, rows: np.ndarray) -> None:
        """Write every agent's observation into its row of ``rows``, zero-padded: agent ``k``'s observation (what
        :meth:`observe` gives it) into ``rows[k, :size]``, zeros into the rest, cast to ``rows``' dtype.

        One take from the source buffer of an index laid out like ``rows`` (padding gathers a zero entry)
        and one cast copy, instead of a dict of slices written row by row.

        :param rows: ``(n_agents, width)`` with ``width`` at least the largest observation size
        """
        data = self._mujoco_env.data
        if data is not self._data:
            self._bind(data)
        width = rows.shape[1]
        index = self._row_indices.get(width)
        if index is None:
            index = self._row_indices[width] = self._row_index(width)
        rows[...] = self._fill(data).take(index).reshape(len(self.agents), width)

    def _row_index(self, width: int) -> np.ndarray:
        """The gather index of :meth:`observe_rows` for rows of ``width`` entries."""
        if width < max(b - a for _, a, b in self._slices):
            raise ValueError(f"rows of width {width} cannot hold the observations ({[b - a for _, a, b in self._slices]}).")
        index = np.full(len(self.agents) * width, self._zero_slot, dtype=np.intp)
        for k, (_, a, b) in enumerate(self._slices):
            index[k * width : k * width + b - a] = self._index[a:b]
        return index

    def observe_data(self, data: Any) -> dict[str, np.ndarray]:
        """Every agent's observation of ``data`` (anything with the fields of ``MjData``; slow path).

        :param data: the data to observe
        :return: agent name -> float64 observation
        """
        flat = self._fill(data).take(self._index)
        return {agent: flat[a:b] for agent, a, b in self._slices}

    # --- checks ------------------------------------------------------------------------------------
    def _disagreeing_pieces(self, probes: list[_Probe]) -> list[_Piece]:
        """The gathered pieces whose gather differs from the piece itself, bit for bit, on some probe."""
        wrong: dict[int, _Piece] = {}
        for probe in probes:
            try:
                buffer = self._fill_without_opaque(probe)
            except Exception:  # pragma: no cover - the probes hold every field the plan reads
                return [p for agent in self._agent_pieces for p in agent if p.sources is not None]
            start = 0
            for piece in (p for agent in self._agent_pieces for p in agent):
                stop = start + piece.length
                if piece.sources is not None and id(piece) not in wrong:
                    try:
                        expected = piece.produce(probe)
                    except Exception:
                        expected = None
                    if expected is None or not _same_bits(buffer.take(self._index[start:stop]), expected):
                        wrong[id(piece)] = piece
                start = stop
        return list(wrong.values())

    def _fill_without_opaque(self, probe: _Probe) -> np.ndarray:
        """The buffer for a probe, opaque slots left as they are (they are ``produce`` itself: exact)."""
        if self._raw_fields:
            np.concatenate([np.reshape(getattr(probe, f), -1) for f in self._raw_fields], out=self._raw_out)
        for _, field, lo, hi, out in self._clip_views:
            _clip(np.reshape(getattr(probe, field), -1), lo, hi, out=out)
        return self._buffer

    def _check_against_build_obs(self, env: Any, probes: list[_Probe]) -> None:
        """The whole plan against ``build_obs`` itself, on the real data and on the probes."""
        from gymnasium_robotics.envs.multiagent_mujoco.obsk import build_obs

        def stock(data: Any) -> list[np.ndarray]:
            return [
                build_obs(data, env.k_dicts[i], env.local_categories, env.mujoco_globals, env.global_categories)
                for i in range(len(self.agents))
            ]

        datas: list[Any] = [self._data]
        for probe in probes:
            try:
                stock(probe)
            except Exception:
                continue  # a piece the probe cannot stand in for: it is opaque, the real data checks it
            datas.append(probe)
        for data in datas:
            expected = stock(data)
            try:
                ours = self.observe_data(data)
            except Inexpressible:
                if data is self._data:
                    raise
                continue  # a computed piece's length depends on the data: the probe has other lengths
            for agent, want in zip(self.agents, expected):
                if want.dtype != np.float64 or want.ndim != 1:
                    raise Inexpressible(f"build_obs returns {agent} a {want.dtype} array of shape {want.shape}")
                if not _same_bits(ours[agent], want):
                    raise Inexpressible(f"the gather disagrees with build_obs for {agent}")  # pragma: no cover

    # --- introspection -----------------------------------------------------------------------------
    @property
    def n_pieces(self) -> int:
        """How many pieces ``build_obs``' walk has for all agents together."""
        return sum(len(agent) for agent in self._agent_pieces)

    @property
    def opaque_pieces(self) -> list[str]:
        """Labels of the pieces called every step (not gathers), e.g. Reacher's ``sin``/``cos``."""
        return [piece.label for piece, _ in self._opaque]

    @property
    def clipped_fields(self) -> list[tuple[str, float, float]]:
        """``(field, lo, hi)`` of every clipped copy of a field in the source buffer."""
        return [(field, lo, hi) for field, lo, hi, _ in self._clipped]
