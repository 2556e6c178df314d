"""The augmented Markov model of the paper's section 2.1.2 (docs/design.md#model-updates).

For every transition (s, a, s') the model keeps a raw count c, a transition probability p, a
duration d and, for each tracked module j, a short-term reward r_j, a termination
probability z_j and a long-term reward q_j. An action is a primitive or a module call; both are
columns of the same action axis.

Only the transitions the agent has observed are stored, in the compact layout of
:mod:`tactile_rl.kernels.sparse_rows` (every quantity of an entry together, rows by (s, a)
with room to grow): memory is O(entries + S * A), not O(S^2 * A) (docs/design.md#sparse-model).
The dense arrays ``counts``, ``p``, ``d``, ``r``, ``z``, ``q``, ``dq`` are made on request, as
copies (:meth:`AugmentedMarkovModel.load_dense` writes dense values back); ``state_dict``
holds the entries themselves (:data:`STATE_KEYS`), so a checkpoint is as small as the model.
The model may carry leading agent dimensions
(``batch_shape``): N independent agents share one module and are updated together. The
updates run as compiled loops (:mod:`tactile_rl.kernels`), one agent at a time and, as Eq. 1
requires, sequential in time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from tactile_rl.config import ModelConfig
from tactile_rl.kernels import long_term_reward as kernel
from tactile_rl.kernels import sparse_rows
from tactile_rl.kernels.samples import apply_samples

SAMPLE_KEYS = ("state", "action", "next_state", "duration", "reward", "termination")
"""Keys every sample batch must carry; ``failure`` and ``valid`` are optional."""
SHARED_QUANTITIES = ("counts", "p", "d")
"""The dense quantities of one value per (s, a, s'), ``[*B, S, A, S]``, in
``state_dict`` order."""
MODULE_QUANTITIES = ("r", "z", "q", "dq")
"""The per-module quantities; their dense views are ``[*B, M, S, A, S]``, or transition-major
as ``<name>_by_entry`` ``[*B, S, A, S, M]``."""
STATE_KEYS = ("shape", "entry", "entry_values")
"""The model's ``state_dict``: ``shape`` int64 ``[4]``, the agents (flattened), S, A and M of
the model that saved it; ``entry`` int64 ``[E]``, each stored (s, a, s') of agent b as the key
``((b * S + s) * A + a) * S + s'``, in increasing order; ``entry_values`` float64 ``[E, W]``,
its quantities in the columns of :mod:`tactile_rl.kernels.sparse_rows` (c, p, d, then each
module's r, z, q, dq)."""
FIRST_POOL = 64
"""Entries an agent's pool holds at the start."""


class AugmentedMarkovModel(nn.Module):
    """Counts, p, d and per-module r, z, q with the paper's forgetting updates.

    Args:
        n_states: |S|.
        n_actions: |A|, primitives and callable modules together.
        n_modules: modules whose reward and termination the model tracks (r_j, z_j, q_j).
        config: the update weights (Table 1).
        batch_shape: leading agent dimensions, ``()`` for a single agent.

    Examples:
        >>> model = AugmentedMarkovModel(3, 2, 1, ModelConfig())
        >>> model.update_episode({"state": torch.tensor([0]), "action": torch.tensor([1]),
        ...     "next_state": torch.tensor([1]), "duration": torch.tensor([1.0]),
        ...     "reward": torch.tensor([[1.0]]), "termination": torch.tensor([[0.0]])})
        >>> model.p[0, 1].tolist(), model.r[0, 0, 1, 1].item()
        ([0.0, 1.0, 0.0], 0.2)
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        n_modules: int,
        config: ModelConfig | None = None,
        batch_shape: Sequence[int] = (),
    ) -> None:
        super().__init__()
        for name, value, least in (
            ("n_states", n_states, 1),
            ("n_actions", n_actions, 1),
            ("n_modules", n_modules, 0),
        ):
            if int(value) != value or value < least:
                raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
        self.n_states = int(n_states)
        self.n_actions = int(n_actions)
        self.n_modules = int(n_modules)
        self.config = config if config is not None else ModelConfig()
        self.batch_shape = torch.Size(batch_shape)
        self._clear()

    def _clear(self, pool: int = FIRST_POOL) -> None:
        """No entries; every agent's pool holds ``pool``."""
        n, SA = self.batch_shape.numel(), self.n_states * self.n_actions
        rows = np.zeros((n, SA), dtype=np.int64)
        self.rows: tuple[np.ndarray, ...] = (rows, rows.copy(), rows.copy(),
                                             np.zeros(n, dtype=np.int64))
        self.successor = np.zeros((n, pool), dtype=np.int64)
        self.values = np.zeros((n, pool, sparse_rows.width(self.n_modules)))

    @property
    def layout(self) -> tuple[np.ndarray, ...]:
        """The compact layout ``(row_start, row_len, row_cap, used, successor, values)`` that
        the kernels take (:mod:`tactile_rl.kernels.sparse_rows`)."""
        return (*self.rows, self.successor, self.values)

    @property
    def dense_size(self) -> int:
        """How many values one dense quantity would hold, ``B * S * A * S``."""
        return self.batch_shape.numel() * self.n_states * self.n_actions * self.n_states

    def entries(self) -> Tensor:
        """``[*B]``: each agent's stored entries (every (s, a, s') it has observed)."""
        return torch.from_numpy(sparse_rows.count_entries(self.layout)).reshape(
            self.batch_shape)

    # ------------------------------------------------------------ dense views
    def _column(self, column: int) -> np.ndarray:
        """Column ``column`` of every entry as a dense ``[n, S, A, S]`` array."""
        S, A = self.n_states, self.n_actions
        out = np.empty((self.batch_shape.numel(), S, A, S))
        sparse_rows.to_dense(self.layout, column, out)
        return out

    def dense(self, name: str) -> Tensor:
        """Quantity ``name`` as a new dense tensor: ``counts``, ``p``, ``d``
        ``[*B, S, A, S]``; ``r``, ``z``, ``q``, ``dq`` ``[*B, M, S, A, S]``; their
        ``<name>_by_entry`` forms ``[*B, S, A, S, M]``."""
        S, A, M = self.n_states, self.n_actions, self.n_modules
        if name in SHARED_QUANTITIES:
            column = (sparse_rows.COUNT, sparse_rows.P, sparse_rows.D)[
                SHARED_QUANTITIES.index(name)]
            return torch.from_numpy(self._column(column)).reshape(*self.batch_shape, S, A, S)
        base = name.removesuffix("_by_entry")
        if base not in MODULE_QUANTITIES:
            raise KeyError(f"the model has no quantity {name!r}")
        first = sparse_rows.columns(M)[MODULE_QUANTITIES.index(base)]
        by_module = np.stack([self._column(first + j) for j in range(M)], axis=1) if M else \
            np.zeros((self.batch_shape.numel(), 0, S, A, S))
        tensor = torch.from_numpy(by_module).reshape(*self.batch_shape, M, S, A, S)
        return tensor.movedim(-4, -1).contiguous() if name != base else tensor

    @property
    def counts(self) -> Tensor:
        """[*B, S, A, S] raw transition counts c, never forgotten (a dense copy)."""
        return self.dense("counts")

    @property
    def p(self) -> Tensor:
        """[*B, S, A, S] transition probabilities; 0 outside the support (a dense copy)."""
        return self.dense("p")

    @property
    def d(self) -> Tensor:
        """[*B, S, A, S] durations in primitive steps (a dense copy)."""
        return self.dense("d")

    @property
    def r(self) -> Tensor:
        """[*B, M, S, A, S] short-term rewards r_j (a dense copy)."""
        return self.dense("r")

    @property
    def z(self) -> Tensor:
        """[*B, M, S, A, S] termination probabilities z_j (a dense copy)."""
        return self.dense("z")

    @property
    def q(self) -> Tensor:
        """[*B, M, S, A, S] long-term rewards q_j (a dense copy)."""
        return self.dense("q")

    @property
    def dq(self) -> Tensor:
        """[*B, M, S, A, S] the last episode's change of q_j (a dense copy)."""
        return self.dense("dq")

    @property
    def support(self) -> Tensor:
        """Bool [*B, S, A, S]: the transitions the model currently holds (p > 0)."""
        return self.p > 0

    @property
    def tried(self) -> Tensor:
        """Bool [*B, S, A]: state-action pairs with at least one supported successor."""
        supported = sparse_rows.rows_with(self.layout, self.n_states, sparse_rows.P)
        return torch.from_numpy(supported).reshape(*self.batch_shape, self.n_states,
                                                   self.n_actions)

    def recorded(self) -> np.ndarray:
        """Bool ``[n, S, A]`` (agents flattened): the (s, a) with at least one recorded
        transition (c > 0, pruned or not)."""
        return sparse_rows.rows_with(self.layout, self.n_states, sparse_rows.COUNT)

    def arrivals(self, primitives: int | None = None) -> Tensor:
        """[*B, S']: how many recorded transitions through the first ``primitives`` actions
        led to each s' (``None``: every action). The explorer counts the primitives, so that a
        module call does not count the states it reaches twice."""
        out = np.empty((self.batch_shape.numel(), self.n_states))
        sparse_rows.arrivals(self.layout, self.n_states,
                             self.n_actions if primitives is None else int(primitives), out)
        return torch.from_numpy(out).reshape(*self.batch_shape, self.n_states)

    def load_dense(self, **quantities: Tensor | np.ndarray) -> None:
        """Set quantities from dense arrays (the names and shapes of :meth:`dense`); the
        others keep their values. The entries become every (s, a, s') where any quantity is
        non-zero."""
        n, S, A, M = self.batch_shape.numel(), self.n_states, self.n_actions, self.n_modules
        shared: dict[str, np.ndarray] = {}
        per_module: dict[str, np.ndarray] = {}  # [n, S, A, S, M]
        for name in (*SHARED_QUANTITIES, *MODULE_QUANTITIES):
            given = quantities.pop(name, None)
            by_entry = quantities.pop(f"{name}_by_entry", None)
            if given is not None and by_entry is not None:
                raise ValueError(f"give {name!r} or {name + '_by_entry'!r}, not both")
            if name in SHARED_QUANTITIES:
                value = self.dense(name) if given is None else given
                shared[name] = _dense_array(value, (*self.batch_shape, S, A, S), name
                                            ).reshape(n, S, A, S)
            else:
                if by_entry is not None:
                    value = _dense_array(by_entry, (*self.batch_shape, S, A, S, M),
                                         f"{name}_by_entry")
                elif given is not None:
                    value = np.moveaxis(_dense_array(given, (*self.batch_shape, M, S, A, S),
                                                     name), -4, -1)
                else:
                    value = self.dense(f"{name}_by_entry").numpy()
                per_module[name] = value.reshape(n, S, A, S, M)
        if quantities:
            raise KeyError(f"the model has no quantity {', '.join(map(repr, quantities))}")
        stored = np.zeros((n, S, A, S), dtype=np.bool_)
        for value in shared.values():
            stored |= value != 0
        for value in per_module.values():
            stored |= (value != 0).any(axis=-1)
        where = np.nonzero(stored)  # in (b, s, a, s') order: the keys' increasing order
        values = np.empty((len(where[0]), sparse_rows.width(M)))
        for name, column in zip(SHARED_QUANTITIES, (sparse_rows.COUNT, sparse_rows.P,
                                                     sparse_rows.D), strict=True):
            values[:, column] = shared[name][where]
        for name, first in zip(MODULE_QUANTITIES, sparse_rows.columns(M), strict=True):
            values[:, first:first + M] = per_module[name][where]
        self._load_entries(np.ravel_multi_index(where, stored.shape), values)

    def _load_entries(self, keys: np.ndarray, values: np.ndarray) -> None:
        """Make the entries ``keys`` (:data:`STATE_KEYS`' ``entry``, increasing) with their
        ``values`` ``[E, W]`` the model's whole content."""
        n, S, A = self.batch_shape.numel(), self.n_states, self.n_actions
        SA = S * A
        agent, rest = np.divmod(keys, SA * S)
        sa, s2 = np.divmod(rest, S)
        per_agent = np.bincount(agent, minlength=n)
        self._clear(pool=max(FIRST_POOL, int(per_agent.max(initial=0))))
        row_start, row_len, row_cap, used = self.rows
        first = np.cumsum(per_agent) - per_agent
        for b in range(n):
            mine = slice(first[b], first[b] + per_agent[b])
            lengths = np.bincount(sa[mine], minlength=SA)
            row_len[b] = row_cap[b] = lengths
            row_start[b] = np.cumsum(lengths) - lengths
            used[b] = per_agent[b]
            self.successor[b, :per_agent[b]] = s2[mine]
            self.values[b, :per_agent[b]] = values[mine]

    def _entries(self) -> tuple[np.ndarray, np.ndarray]:
        """Every stored entry as (keys ``[E]``, values ``[E, W]``), in the keys' increasing
        order (:data:`STATE_KEYS`)."""
        row_start, row_len, _, _ = self.rows
        S, SA = self.n_states, self.n_states * self.n_actions
        keys, values = [], []
        for b in range(self.batch_shape.numel()):
            lengths = row_len[b]
            sa = np.repeat(np.arange(SA), lengths)
            offset = np.arange(len(sa)) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            index = row_start[b][sa] + offset
            keys.append((b * SA + sa) * S + self.successor[b, index])
            values.append(self.values[b, index])
        return np.concatenate(keys), np.concatenate(values)

    # ------------------------------------------------------------- state dict
    def _save_to_state_dict(self, destination: dict[str, Any], prefix: str,
                            keep_vars: bool) -> None:
        keys, values = self._entries()
        shape = (self.batch_shape.numel(), self.n_states, self.n_actions, self.n_modules)
        destination[prefix + "shape"] = torch.tensor(shape, dtype=torch.int64)
        destination[prefix + "entry"] = torch.from_numpy(keys)
        destination[prefix + "entry_values"] = torch.from_numpy(values)

    def _load_from_state_dict(self, state_dict: Mapping[str, Any], prefix: str,
                              local_metadata: Any, strict: bool, missing_keys: list[str],
                              unexpected_keys: list[str], error_msgs: list[str]) -> None:
        given = {key: state_dict[prefix + key] for key in STATE_KEYS if prefix + key in state_dict}
        missing_keys.extend(prefix + key for key in STATE_KEYS if key not in given)
        if strict:
            for key in state_dict:
                if key.startswith(prefix) and key[len(prefix):] not in STATE_KEYS \
                        and "." not in key[len(prefix):]:
                    unexpected_keys.append(key)
        if len(given) < len(STATE_KEYS):
            return
        try:
            self._load_entries(*self._checked_entries(given))
        except ValueError as error:
            error_msgs.append(str(error))

    def _checked_entries(self, given: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """A saved state's (keys, values), or a clear error if it is not this model's."""
        shape = tuple(int(x) for x in torch.as_tensor(given["shape"]).tolist())
        mine = (self.batch_shape.numel(), self.n_states, self.n_actions, self.n_modules)
        if shape != mine:
            names = ("agents", "states", "actions", "tracked modules")
            differ = ", ".join(f"{name} {a} (this model {b})"
                               for name, a, b in zip(names, shape, mine, strict=True) if a != b)
            raise ValueError(f"the saved Markov model has other dimensions: {differ}")
        keys = torch.as_tensor(given["entry"]).numpy().astype(np.int64, copy=False)
        values = torch.as_tensor(given["entry_values"]).numpy().astype(np.float64, copy=False)
        n, S, A, M = mine
        if keys.ndim != 1 or values.shape != (len(keys), sparse_rows.width(M)):
            raise ValueError(f"the saved model's entry {tuple(keys.shape)} and entry_values "
                             f"{tuple(values.shape)} do not match: expected [E] and "
                             f"[E, {sparse_rows.width(M)}]")
        if len(keys) and (keys[0] < 0 or keys[-1] >= n * S * A * S
                          or not (np.diff(keys) > 0).all()):
            raise ValueError("the saved model's entries are not increasing keys of its "
                             "(agent, s, a, s')")
        return keys, values

    @classmethod
    def saved(cls, state: Mapping[str, Any], prefix: str = "model.") -> AugmentedMarkovModel:
        """The model a ``state_dict`` (under ``prefix``, e.g. an agent's ``model.``) holds, to
        read its dense views (its update weights are the defaults, unknown to the state)."""
        n, S, A, M = (int(x) for x in torch.as_tensor(state[prefix + "shape"]).tolist())
        model = cls(S, A, M, batch_shape=(n,))
        model.load_state_dict({key: state[prefix + key] for key in STATE_KEYS})
        return model

    # ----------------------------------------------------------------- updates
    def update_episode(self, samples: Mapping[str, Tensor]) -> Tensor:
        """Process one episode's samples in time order, then update q
        (docs/design.md#model-updates).

        Args:
            samples: tensors of shape ``[*B, N]`` (``reward``, ``termination`` and
                ``failure``: ``[*B, N, M]``): ``state``, ``action``, ``next_state``,
                ``duration`` (primitive steps), ``reward`` and ``termination`` (the observed
                v of Eq. 1 per module), optional bool ``failure`` (module j ended this call
                by tau_z: ``-w_f`` goes to r_j(s, a, .)) and optional bool ``valid`` (padding
                for agents with fewer samples).

        Returns:
            The progress of every tracked module, ``[*B, M]`` (see :meth:`progress`).
        """
        arrays = self._check_samples(samples)
        return torch.from_numpy(self.update_arrays(*arrays)).reshape(*self.batch_shape,
                                                                      self.n_modules)

    def update_arrays(self, state: np.ndarray, action: np.ndarray, next_state: np.ndarray,
                      duration: np.ndarray, reward: np.ndarray, termination: np.ndarray,
                      failure: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """:meth:`update_episode` on NumPy arrays ``[agents, N]`` (``[agents, N, M]`` for
        reward, termination and failure) of the right dtypes, unchecked: the engine's own
        records, which are in range by construction. Returns the progress ``[agents, M]``."""
        self._apply_samples(state, action, next_state, duration, reward, termination, failure,
                            valid)
        return self._update_long_term_reward()

    def _check_samples(self, samples: Mapping[str, Tensor]) -> tuple[np.ndarray, ...]:
        missing = [key for key in SAMPLE_KEYS if key not in samples]
        if missing:
            raise KeyError(f"samples lack key(s): {', '.join(missing)}")
        lead = tuple(torch.as_tensor(samples["state"]).shape)
        if lead[:-1] != tuple(self.batch_shape):
            raise ValueError(
                f"samples have batch shape {lead[:-1]}, model has {tuple(self.batch_shape)}"
            )
        n_agents = int(np.prod(lead[:-1], dtype=np.int64))
        n = lead[-1]
        m = self.n_modules

        def flat(key: str, trailing: tuple[int, ...], dtype: type) -> np.ndarray:
            value = torch.as_tensor(samples[key]).detach().cpu()
            if tuple(value.shape) != lead + trailing:
                raise ValueError(f"samples[{key!r}] has shape {tuple(value.shape)}, "
                                 f"expected {lead + trailing}")
            return value.numpy().astype(dtype, copy=False).reshape(n_agents, n, *trailing)

        state = flat("state", (), np.int64)
        action = flat("action", (), np.int64)
        next_state = flat("next_state", (), np.int64)
        duration = flat("duration", (), np.float64)
        reward = flat("reward", (m,), np.float64)
        termination = flat("termination", (m,), np.float64)
        failure = (flat("failure", (m,), np.bool_) if "failure" in samples
                   else np.zeros((n_agents, n, m), dtype=np.bool_))
        valid = (flat("valid", (), np.bool_) if "valid" in samples
                 else np.ones((n_agents, n), dtype=np.bool_))
        for name, index, bound in (("state", state, self.n_states),
                                   ("next_state", next_state, self.n_states),
                                   ("action", action, self.n_actions)):
            used = index[valid]
            if used.size and (used.min() < 0 or used.max() >= bound):
                raise ValueError(f"samples[{name!r}] must lie in [0, {bound}), "
                                 f"got values in [{used.min()}, {used.max()}]")
        if valid.any() and duration[valid].min() < 1:
            raise ValueError("samples['duration'] must be >= 1 primitive step")
        return state, action, next_state, duration, reward, termination, failure, valid

    def _apply_samples(
        self,
        state: np.ndarray,  # [agents, N]
        action: np.ndarray,
        next_state: np.ndarray,
        duration: np.ndarray,
        reward: np.ndarray,  # [agents, N, M]
        termination: np.ndarray,  # [agents, N, M]
        failure: np.ndarray,  # [agents, N, M] bool
        valid: np.ndarray,  # [agents, N] bool
    ) -> None:
        cfg = self.config
        weights = (float(cfg.w_p), float(cfg.w_d), float(cfg.w_r), float(cfg.w_z),
                   float(cfg.w_f), float(cfg.w_o))
        samples = (state, action, next_state, duration, reward, termination, failure, valid)
        resume = np.zeros(self.batch_shape.numel(), dtype=np.int64)
        while not apply_samples(self.layout, samples, weights, self.n_actions, resume):
            self._grow(2 * state.shape[1])

    def _grow(self, new_rows: int) -> None:
        """Repack every agent's pool into one with room for ``new_rows`` more rows to double
        (at least twice the room its rows take now)."""
        room = int(sparse_rows.live_room(self.layout))
        size = max(2 * room, room + 2 * new_rows * sparse_rows.FIRST_ROOM, FIRST_POOL)
        n = self.batch_shape.numel()
        successor = np.zeros((n, size), dtype=np.int64)
        values = np.zeros((n, size, self.values.shape[2]))
        sparse_rows.repack(self.layout, successor, values)
        self.successor, self.values = successor, values

    def _update_long_term_reward(self) -> np.ndarray:
        """q_j <- (1 - w_q) q_j + w_q r_j on the support; dq_j = q_new - q_old there and 0
        elsewhere (pruning clears it); returns the progress (the config's form). One
        compiled pass over the supported entries."""
        out = np.empty((self.batch_shape.numel(), self.n_modules))
        kernel.update_long_term_reward(self.layout, float(self.config.w_q), self.n_states,
                                       self._form_code(self.config.progress), out)
        return out

    @staticmethod
    def _form_code(form: str) -> int:
        if form not in kernel.PROGRESS_FORMS:
            raise ValueError(f"progress form must be one of {', '.join(kernel.PROGRESS_FORMS)}; "
                             f"got {form!r}")
        return kernel.PROGRESS_FORMS.index(form)

    def progress(self, form: str | None = None) -> Tensor:
        """Each tracked module's progress from the last q update, ``[*B, M]``
        (docs/design.md#progress).

        ``max`` (default): max over (s, a) of sum_s' |p(s'|s,a) dq_j(s,a,s')|;
        ``sum``: Eq. 10 as printed, the sum over all (s, a, s');
        ``mean``: the sum divided by the number of supported (s, a);
        ``per-state``: max over s of :meth:`state_progress`.
        """
        out = np.empty((self.batch_shape.numel(), self.n_modules))
        kernel.progress(self.layout, self.n_states,
                        self._form_code(form or self.config.progress), out)
        return torch.from_numpy(out).reshape(*self.batch_shape, self.n_modules)

    def state_progress(self) -> Tensor:
        """Each tracked module's progress per state from the last q update, ``[*B, S, M]``:
        r_j(s) = sum over a, s' of |p(s'|s,a) dq_j(s,a,s')| (the ``per-state`` form; under it
        the progressor's reward for calling inSkill j in state s)."""
        out = np.empty((self.batch_shape.numel(), self.n_states, self.n_modules))
        kernel.state_progress(self.layout, out)
        return torch.from_numpy(out).reshape(*self.batch_shape, self.n_states, self.n_modules)


def _dense_array(value: Tensor | np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a float64 NumPy array of ``shape``, or a clear error naming ``name``."""
    array = (value.detach().cpu().numpy() if isinstance(value, Tensor)
             else np.asarray(value)).astype(np.float64, copy=False)
    if array.shape != shape:
        raise ValueError(f"{name} has shape {array.shape}, the model's is {shape}")
    return array
