"""Streaming IIR filtering in torch: scipy-designed second-order sections, applied in blocks.

The paper (section 3.2.1) high-passes the MEMS signals at 0.5 Hz and notches the 50 Hz mains.
A 0.5 Hz high-pass cannot act inside one 0.33 s window alone, so the filter runs as a stream:
its state carries from one window to the next (docs/design.md#signal-pipeline).

:func:`design_filter_sos` designs the cascade with ``scipy.signal`` (Butterworth high-pass,
``iirnotch``) as second-order sections (SOS). :class:`BlockSosFilter` applies it in torch
without a Python loop over samples. An LTI filter with state ``z`` (the SOS cascade's
transposed-direct-form-II registers, 2 per section, in scipy's ``zi`` layout) maps a block of
``L`` inputs ``x`` to its outputs ``y`` and next state ``z'`` linearly::

    [y, z'] = x @ W_x + z @ W_z          # W_x: [L, L + S], W_z: [S, L + S]

so one block is one matrix product over all batch rows. The matrices are the cascade's exact
responses to unit impulses and unit states, computed once with ``scipy.signal.sosfilt`` in
float64; the result equals running ``sosfilt`` over the whole stream up to float64 rounding.
Long windows are cut into blocks of at most ``max_block`` samples, so the cost stays linear
in the window length.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal
import torch
from torch import Tensor, nn

DEFAULT_MAX_BLOCK = 64
"""Longest block applied as one matrix product (samples). The cost per sample grows with
the block (about L + S multiply-adds); on 500 x 16 windows of 125, blocks of 32-64 ran 25%
faster than 128 (single thread), while fewer, larger blocks mean fewer Python steps."""


def design_filter_sos(
    sample_rate_hz: float,
    *,
    highpass_hz: float | None = 0.5,
    highpass_order: int = 2,
    notch_hz: float | None = 50.0,
    notch_q: float = 30.0,
) -> np.ndarray:
    """Second-order sections of the high-pass followed by the notch.

    Args:
        sample_rate_hz: Sampling rate of the stream (Hz), > 0.
        highpass_hz: Butterworth high-pass cut-off (Hz), in (0, Nyquist); None for none.
        highpass_order: Order of the high-pass (>= 1); order 2 also removes a linear drift.
        notch_hz: Centre of the notch (Hz); None for none. A notch at or above Nyquist
            cannot be realised at this rate: it is an error (it used to be skipped with a
            warning, which a 35.6 Hz sensor's user saw pointed at this library's line).
        notch_q: Quality factor of the notch (centre / -3 dB bandwidth), > 0.

    Returns:
        ``[n_sections, 6]`` float64 SOS rows ``(b0, b1, b2, a0, a1, a2)``; zero rows when
        both filters are off.

    Raises:
        ValueError: if an argument is out of range (the message says which and why).
    """
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise ValueError(f"sample_rate_hz must be a positive number, got {sample_rate_hz!r}")
    nyquist_hz = sample_rate_hz / 2.0
    sections = []
    if highpass_hz is not None:
        if not 0.0 < highpass_hz < nyquist_hz:
            raise ValueError(
                f"highpass_hz must be in (0, {nyquist_hz:g}) (the Nyquist frequency at "
                f"{sample_rate_hz:g} Hz), got {highpass_hz!r}; use None for no high-pass")
        if int(highpass_order) != highpass_order or highpass_order < 1:
            raise ValueError(f"highpass_order must be an integer >= 1, got {highpass_order!r}")
        sections.append(scipy.signal.butter(int(highpass_order), highpass_hz, btype="highpass",
                                            fs=sample_rate_hz, output="sos"))
    if notch_hz is not None:
        if not notch_hz > 0.0:
            raise ValueError(f"notch_hz must be > 0 (or None for no notch), got {notch_hz!r}")
        if not notch_q > 0.0:
            raise ValueError(f"notch_q must be > 0, got {notch_q!r}")
        if notch_hz >= nyquist_hz:
            raise ValueError(
                f"notch_hz = {notch_hz:g} Hz is at or above the Nyquist frequency "
                f"{nyquist_hz:g} Hz of a {sample_rate_hz:g} Hz stream, so no notch can exist "
                f"there (mains above Nyquist is aliased, not removed): set notch_hz=None")
        b, a = scipy.signal.iirnotch(notch_hz, notch_q, fs=sample_rate_hz)
        sections.append(scipy.signal.tf2sos(b, a))
    if not sections:
        return np.zeros((0, 6))
    return np.ascontiguousarray(np.vstack(sections), dtype=np.float64)


def _block_matrices(sos: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """``(W_x [L, L + S], W_z [S, L + S])``: the cascade's responses over ``length`` samples.

    Row k of ``W_x`` is the output and final state for a unit impulse at sample k from zero
    state; row j of ``W_z`` is the output and final state for zero input from unit state j.
    """
    n_sections = sos.shape[0]
    n_states = 2 * n_sections
    impulses = np.eye(length)  # [L inputs, L samples]
    y_x, zf_x = scipy.signal.sosfilt(sos, impulses, axis=-1,
                                     zi=np.zeros((n_sections, length, 2)))
    unit_states = np.eye(n_states).reshape(n_states, n_sections, 2).transpose(1, 0, 2)
    y_z, zf_z = scipy.signal.sosfilt(sos, np.zeros((n_states, length)), axis=-1,
                                     zi=np.ascontiguousarray(unit_states))
    # zf: [n_sections, rows, 2] -> [rows, S] in the state layout (section-major).
    zf_x = zf_x.transpose(1, 0, 2).reshape(length, n_states)
    zf_z = zf_z.transpose(1, 0, 2).reshape(n_states, n_states)
    return np.hstack([y_x, zf_x]), np.hstack([y_z, zf_z])


class BlockSosFilter(nn.Module):
    """An SOS cascade applied to ``[..., T]`` blocks with explicit state ``[..., S]``.

    The state layout is scipy's ``zi`` with the section axis flattened: ``S = 2 n_sections``
    and entry ``2 i + j`` is ``zi[i, ..., j]``. The matrices are non-persistent buffers (they
    follow ``.to(device)`` but are not saved: they are a pure function of ``sos``).

    Args:
        sos: ``[n_sections, 6]`` second-order sections (e.g. from :func:`design_filter_sos`).
        max_block: Longest block applied as one matrix product (samples).

    Examples:
        >>> sos = design_filter_sos(380.0)
        >>> filt = BlockSosFilter(sos)
        >>> x = torch.randn(4, 125, dtype=torch.float64)
        >>> y, state = filt(x, torch.zeros(4, filt.num_states, dtype=torch.float64))
        >>> y.shape, state.shape
        (torch.Size([4, 125]), torch.Size([4, 4]))
    """

    step_state: Tensor  # [S] float64, the steady state of a unit step input

    def __init__(self, sos: np.ndarray, max_block: int = DEFAULT_MAX_BLOCK) -> None:
        super().__init__()
        sos = np.asarray(sos, dtype=np.float64)
        if sos.ndim != 2 or sos.shape[1] != 6:
            raise ValueError(f"sos must have shape [n_sections, 6], got {list(sos.shape)}")
        if max_block < 1:
            raise ValueError(f"max_block must be >= 1, got {max_block!r}")
        self.sos = sos
        self.num_states = 2 * sos.shape[0]
        self.max_block = int(max_block)
        steady = scipy.signal.sosfilt_zi(sos).reshape(-1) if sos.shape[0] else np.zeros(0)
        self.register_buffer("step_state", torch.from_numpy(steady.copy()), persistent=False)
        self._lengths: list[int] = []

    @property
    def is_identity(self) -> bool:
        """True when there is no section (both filters off): the output is the input."""
        return self.num_states == 0

    def _matrices(self, length: int) -> tuple[Tensor, Tensor]:
        """The block matrices for ``length`` samples, built on first use and kept."""
        name_x, name_z = f"w_x_{length}", f"w_z_{length}"
        if length not in self._lengths:
            w_x, w_z = _block_matrices(self.sos, length)
            device = self.step_state.device
            self.register_buffer(name_x, torch.from_numpy(w_x).to(device), persistent=False)
            self.register_buffer(name_z, torch.from_numpy(w_z).to(device), persistent=False)
            self._lengths.append(length)
        w_x_tensor, w_z_tensor = self.get_buffer(name_x), self.get_buffer(name_z)
        return w_x_tensor, w_z_tensor

    def steady_state(self, first_sample: Tensor) -> Tensor:
        """``[..., S]`` the state of a stream that was constant at ``first_sample`` ``[...]``."""
        return first_sample.unsqueeze(-1).to(self.step_state.dtype) * self.step_state

    def forward(self, x: Tensor, state: Tensor) -> tuple[Tensor, Tensor]:
        """Filter ``x`` ``[..., T]`` (float64) from ``state`` ``[..., S]``.

        Returns:
            ``(y [..., T], next_state [..., S])``.
        """
        if self.is_identity:
            return x, state
        lead, length = x.shape[:-1], x.shape[-1]
        rows = x.reshape(-1, length)  # [N, T]
        z = state.reshape(-1, self.num_states)  # [N, S]
        outputs = []
        for start in range(0, length, self.max_block):
            block = rows[:, start:start + self.max_block]  # [N, L]
            w_x, w_z = self._matrices(block.shape[-1])
            out = torch.addmm(z @ w_z, block, w_x)  # [N, L + S]
            outputs.append(out[:, :block.shape[-1]])
            z = out[:, block.shape[-1]:]
        y = outputs[0] if len(outputs) == 1 else torch.cat(outputs, dim=-1)
        return y.reshape(*lead, length), z.reshape(*lead, self.num_states)
