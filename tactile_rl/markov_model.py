"""The augmented Markov model of the paper's section 2.1.2 (docs/design.md#model-updates).

For every transition (s, a, s') the model keeps a raw count c, a transition probability p, a
duration d and, for each tracked module j, a short-term reward r_j, a termination
probability z_j and a long-term reward q_j. An action is a primitive or a module call; both are
columns of the same action axis.

All state lives in float64 buffers so that ``state_dict`` saves it. Every buffer may carry
leading agent dimensions (``batch_shape``): N independent agents share one module and are
updated together. The updates run as compiled loops (:mod:`tactile_rl.kernels`) on NumPy
views of the buffers (the buffers are CPU tensors, so the views write through), one agent at
a time and, as Eq. 1 requires, sequential in time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from tactile_rl.config import ModelConfig
from tactile_rl.kernels import long_term_reward as kernel
from tactile_rl.kernels.samples import apply_samples
from tactile_rl.numpy_views import BufferViews

SAMPLE_KEYS = ("state", "action", "next_state", "duration", "reward", "termination")
"""Keys every sample batch must carry; ``failure`` and ``valid`` are optional."""


class AugmentedMarkovModel(BufferViews):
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

    counts: Tensor  # [*B, S, A, S] raw transition counts c, never forgotten
    p: Tensor  # [*B, S, A, S] transition probabilities; 0 outside the support
    d: Tensor  # [*B, S, A, S] durations in primitive steps
    # Per module, stored transition-major, [*B, S, A, S, M], so that one transition's values
    # for every module are neighbours in memory (the updates and the solver read them per
    # supported transition); the properties r, z, q, dq give them module-first.
    r_by_entry: Tensor  # short-term rewards r_j
    z_by_entry: Tensor  # termination probabilities z_j
    q_by_entry: Tensor  # long-term rewards q_j
    dq_by_entry: Tensor  # the last episode's change of q_j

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
        sas = (*self.batch_shape, self.n_states, self.n_actions, self.n_states)
        sasm = (*self.batch_shape, self.n_states, self.n_actions, self.n_states, self.n_modules)
        f64 = torch.float64
        self.register_buffer("counts", torch.zeros(sas, dtype=f64))
        self.register_buffer("p", torch.zeros(sas, dtype=f64))
        self.register_buffer("d", torch.zeros(sas, dtype=f64))
        for name in ("r", "z", "q", "dq"):
            self.register_buffer(f"{name}_by_entry", torch.zeros(sasm, dtype=f64))

    # ------------------------------------------------------------------ views
    @property
    def r(self) -> Tensor:
        """[*B, M, S, A, S] short-term rewards r_j (a view: writes go to the model)."""
        return self.r_by_entry.movedim(-1, -4)

    @property
    def z(self) -> Tensor:
        """[*B, M, S, A, S] termination probabilities z_j (a view)."""
        return self.z_by_entry.movedim(-1, -4)

    @property
    def q(self) -> Tensor:
        """[*B, M, S, A, S] long-term rewards q_j (a view)."""
        return self.q_by_entry.movedim(-1, -4)

    @property
    def dq(self) -> Tensor:
        """[*B, M, S, A, S] the last episode's change of q_j (a view)."""
        return self.dq_by_entry.movedim(-1, -4)

    @property
    def support(self) -> Tensor:
        """Bool [*B, S, A, S]: the transitions the model currently holds (p > 0)."""
        return self.p > 0

    @property
    def tried(self) -> Tensor:
        """Bool [*B, S, A]: state-action pairs with at least one supported successor."""
        return self.support.any(dim=-1)

    def arrivals(self, actions: Sequence[int] | slice | None = None) -> Tensor:
        """[*B, S']: how many recorded transitions through ``actions`` led to each s'.

        ``None`` counts every action; the explorer passes the primitives, so that a module
        call does not count the states it reaches twice.
        """
        counts = self.counts if actions is None else self.counts[..., actions, :]
        return counts.sum(dim=(-3, -2))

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
        counts, p, d, r, z, dq = self.numpy_entries("counts", "p", "d", "r", "z", "dq")
        apply_samples(counts, p, d, r, z, dq, state, action, next_state, duration, reward,
                      termination, failure, valid, float(cfg.w_p), float(cfg.w_d),
                      float(cfg.w_r), float(cfg.w_z), float(cfg.w_f), float(cfg.w_o))

    def numpy_entries(self, *names: str) -> Any:
        """NumPy views of buffers ``names`` as ``[agents, S, A, S]`` (``counts``, ``p``,
        ``d``) or ``[agents, S, A, S, M]`` (``r``, ``z``, ``q``, ``dq``): one array for one
        name, else a tuple."""
        key = "entries:" + ",".join(names)
        return self.numpy_view(key, lambda: self._entry_views(names))

    def _entry_views(self, names: tuple[str, ...]) -> Any:
        agents = self.batch_shape.numel()
        shape = (agents, self.n_states, self.n_actions, self.n_states)
        views = tuple(getattr(self, name).numpy().reshape(shape) if name in ("counts", "p", "d")
                      else getattr(self, f"{name}_by_entry").numpy().reshape(*shape,
                                                                           self.n_modules)
                      for name in names)
        return views[0] if len(views) == 1 else views

    def _flat(self, name: str) -> np.ndarray:
        """A NumPy view of buffer ``name`` as ``[agents, S * A * S]`` (``p``) or
        ``[agents, S * A * S, M]`` (the per-module buffers, ``r``, ``z``, ``q``, ``dq``)."""
        def make() -> np.ndarray:
            entries = self.numpy_entries(name)
            size = self.n_states * self.n_actions * self.n_states
            return entries.reshape(entries.shape[0], size, *entries.shape[4:])
        return self.numpy_view(f"flat:{name}", make)

    def _update_long_term_reward(self) -> np.ndarray:
        """q_j <- (1 - w_q) q_j + w_q r_j on the support; dq_j = q_new - q_old there and 0
        elsewhere (pruning clears it); returns the progress (the config's form). One
        compiled pass over the supported entries."""
        p = self._flat("p")
        out = np.empty((p.shape[0], self.n_modules))
        kernel.update_long_term_reward(p, self._flat("r"), self._flat("q"), self._flat("dq"),
                                       float(self.config.w_q), self.n_states,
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
        p = self._flat("p")
        out = np.empty((p.shape[0], self.n_modules))
        kernel.progress(p, self._flat("dq"), self.n_states,
                        self._form_code(form or self.config.progress), out)
        return torch.from_numpy(out).reshape(*self.batch_shape, self.n_modules)

    def state_progress(self) -> Tensor:
        """Each tracked module's progress per state from the last q update, ``[*B, S, M]``:
        r_j(s) = sum over a, s' of |p(s'|s,a) dq_j(s,a,s')| (the ``per-state`` form; under it
        the progressor's reward for calling inSkill j in state s)."""
        p = self._flat("p")
        out = np.empty((p.shape[0], self.n_states, self.n_modules))
        kernel.state_progress(p, self._flat("dq"), self.n_states, out)
        return torch.from_numpy(out).reshape(*self.batch_shape, self.n_states, self.n_modules)
