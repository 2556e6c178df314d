"""Scripted free, tap and slide movements (paper section 3.2.1): a reusable data recorder.

As on the platform, the finger is programmed to repeat each movement (50 times per surface
in the paper) while the MEMS stream runs on. Each repetition is: go home (lifted), position
at a jittered start pose, a lead-in window, then the labelled movement window:

- ``free``: from a lifted pose, flex or extend the MCP by 0.2 rad and pull or release the
  tendon by 2 N; the finger never reaches the surface;
- ``tap``: from a curled pose above the surface, flex the MCP fast (0.25 rad in 0.1 s), hold
  briefly, and extend back: an impact, then release;
- ``slide``: from a pad contact, the lead-in window starts extending the MCP (the pad slides
  towards the palm) and the movement window continues it with a decelerating MCP target
  (the finger's kinematics speed the pad up as it extends), giving a steady ~16 mm/s pad
  slide at ~1 N.

The recorder can instead perform the slide with the finger's own primitives (``slide=
"primitive"``): from the same pad-contact start pose and a still lead-in window, one extend or
extend+pull primitive (:data:`tactile_rl.envs.finger.simulation.PRIMITIVES`, with its anti-windup,
ramps
and window) is the movement window. That is a slide as the agent's steps make it: the pad
sticks, then slides, speeding up (median ~19 mm/s, up to ~80 mm/s) with contact chatter,
where the ramp slide is steady; the classification task takes its slide references from it
(:mod:`tactile_rl.envs.finger_task`).

Every window of the stream is kept (labels: -1 for home/positioning/lead-in windows), so a
streaming filter (the 0.5 Hz high-pass of ``SpectrumTransform``) sees the signal as it would
on the platform. The recorder's output also serves as calibration for channel selection and
as the reference spectra for the classification task. Recordings can be cached on disk.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tactile_rl.atomic import atomic_path
from tactile_rl.envs.finger.physics import PhysicsTrace
from tactile_rl.envs.finger.simulation import (
    PRIMITIVE_NAMES,
    STEPS_PER_SAMPLE,
    WINDOW_SAMPLES,
    FingerConfig,
    FingerSimulation,
)

MOVEMENTS: tuple[str, ...] = ("free", "tap", "slide")
"""The scripted movement kinds; a movement window's label is its index here."""
CACHE_VERSION = 1
"""Bump when the recorder or the simulation changes what it records."""
_WINDOW_STEPS = WINDOW_SAMPLES * STEPS_PER_SAMPLE  # 375 physics steps
SlideKind = Literal["ramp", "primitive"]
"""How the recorder slides: its own decelerating ramp, or one of the finger's primitives."""
SLIDE_PRIMITIVES: tuple[int, ...] = (PRIMITIVE_NAMES.index("extend"),
                                     PRIMITIVE_NAMES.index("extend+pull"))
"""The primitives a ``slide="primitive"`` repetition draws from (from the pad-contact start
pose both slide the pad towards the palm)."""


@dataclass(frozen=True)
class ContactSummary:
    """What the physics did during one movement window."""

    contact_fraction: float
    """Fraction of the window with any finger-surface contact (> 0.05 N)."""
    max_normal_n: float
    """Largest normal load of the distal phalanx on the surface."""
    starts_free: bool
    """No contact at the window's start."""
    ends_free: bool
    """No contact at the window's end."""
    pad_speed_mm_s: float
    """Median speed of the pad's contact point along the surface while in pad contact."""
    pad_distance_mm: float
    """How far the pad's contact point travelled."""
    sensor_speed_mm_s: float
    """Median speed of the MEMS array's centre along the surface while in pad contact: the
    sliding speed the sensors' skin sees (the pad also turns, so it differs from the contact
    point's)."""
    mean_pad_normal_n: float
    """Mean normal load of the pad while in contact."""


def summarise_contact(trace: PhysicsTrace, dt_s: float) -> ContactSummary:
    """The contact pattern of one window's physics trace."""
    touch = trace.distal_normal_n > 0.05
    pad = trace.pad_normal_n > 0.05
    x_mm = trace.pad_pos_m[:, 0] * 1e3
    if pad.sum() > 2:
        speed = np.abs(np.gradient(x_mm))[pad] / dt_s
        speed_mm_s = float(np.median(speed))
        sensor_x_mm = trace.mems_pos_m[:, 0] * 1e3
        sensor_speed = float(np.median(np.abs(np.gradient(sensor_x_mm))[pad] / dt_s))
        distance = float(np.abs(x_mm[pad][-1] - x_mm[pad][0]))
        mean_normal = float(trace.pad_normal_n[pad].mean())
    else:
        speed_mm_s = distance = mean_normal = sensor_speed = 0.0
    return ContactSummary(
        contact_fraction=float(touch.mean()), max_normal_n=float(trace.distal_normal_n.max()),
        starts_free=not bool(touch[:3].any()), ends_free=not bool(touch[-3:].any()),
        pad_speed_mm_s=speed_mm_s, pad_distance_mm=distance, sensor_speed_mm_s=sensor_speed,
        mean_pad_normal_n=mean_normal)


@dataclass
class Recording:
    """A scripted session's MEMS stream, window by window, with its labels."""

    surface: str
    mems: NDArray[np.float32]
    """[windows, 16, 125] the stream (mV), in time order."""
    label: NDArray[np.int64]
    """[windows] movement index (``MOVEMENTS``) of a movement window, -1 otherwise."""
    repetition: NDArray[np.int64]
    """[windows] the repetition each window belongs to."""
    summary: dict[str, NDArray[np.float64]]
    """Per movement window (in the order of ``label >= 0``): the ``ContactSummary`` fields."""

    @property
    def movement_windows(self) -> NDArray[np.int64]:
        """Indices of the labelled movement windows."""
        return np.flatnonzero(self.label >= 0)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, NDArray[np.generic]] = {
            "surface": np.array(self.surface), "mems": self.mems, "label": self.label,
            "repetition": self.repetition}
        arrays.update({f"summary_{k}": v for k, v in self.summary.items()})
        with atomic_path(path) as tmp, tmp.open("wb") as handle:
            np.savez_compressed(handle, **arrays)  # type: ignore[arg-type]

    @classmethod
    def load(cls, path: Path) -> Recording:
        with np.load(path) as f:
            summary = {k[len("summary_"):]: f[k] for k in f.files if k.startswith("summary_")}
            return cls(str(f["surface"]), f["mems"], f["label"], f["repetition"], summary)


class ScriptedRecorder:
    """Records scripted movements on one surface.

    Args:
        config: the finger (its ``surface`` is the one recorded on).
        seed: seed of the pose jitter and of the sensor noise.
        slide: ``"ramp"``, the recorder's steady slide, or ``"primitive"``, one extend or
            extend+pull primitive of the finger.
    """

    def __init__(self, config: FingerConfig | None = None, seed: int = 0,
                 slide: SlideKind = "ramp") -> None:
        if slide not in ("ramp", "primitive"):
            raise ValueError(f"slide must be 'ramp' or 'primitive', got {slide!r}")
        self.slide: SlideKind = slide
        self.config = config if config is not None else FingerConfig()
        self.simulation = FingerSimulation(self.config, seed=seed)
        self.rng = np.random.default_rng([seed, 7])
        lo, hi = self.config.geometry.mcp_range_rad
        self._rad_per_enc = hi - lo

    def _hold(self, steps: int) -> tuple[float, float, int]:
        return (self.simulation.physics.mcp_target_rad, self.simulation.physics.tension_n, steps)

    def perform(self, kind: str) -> tuple[list[NDArray[np.float64]], NDArray[np.float64]]:
        """Run one repetition of ``kind``; returns the unlabelled windows and the movement
        window (its physics trace is then ``self.simulation.last_trace``)."""
        sim, rng = self.simulation, self.rng
        lead: list[NDArray[np.float64]] = []
        home = sim.position(0.2, 0.1)
        lead += [home[:, :WINDOW_SAMPLES], home[:, WINDOW_SAMPLES:]]
        if kind == "free":
            start = sim.position(rng.uniform(0.1, 0.25), rng.uniform(0.1, 0.3))
        elif kind == "tap":
            start = sim.position(rng.uniform(0.28, 0.32), rng.uniform(0.42, 0.48))
        else:
            start = sim.position(rng.uniform(0.71, 0.73), rng.uniform(0.15, 0.25))
        lead += [start[:, :WINDOW_SAMPLES], start[:, WINDOW_SAMPLES:]]
        if kind == "slide" and self.slide == "primitive":
            lead.append(sim.run_segments([self._hold(_WINDOW_STEPS)]))
            _, _, movement = sim.step(int(rng.choice(SLIDE_PRIMITIVES)))
            return lead, movement
        target = sim.anti_windup()
        tension = sim.physics.tension_n
        if kind == "slide":
            lead.append(sim.run_segments([(target - 0.2, tension + 4.0, _WINDOW_STEPS)]))
            target, tension = sim.physics.mcp_target_rad, sim.physics.tension_n
            total = -rng.uniform(0.083, 0.093)
            shape = np.array([1.5, 1.2, 1.0, 0.8, 0.6])
            segments = []
            for part in shape / shape.sum():
                target += total * part
                tension += 0.4
                segments.append((target, tension, _WINDOW_STEPS // 5))
        else:
            lead.append(sim.run_segments([self._hold(_WINDOW_STEPS)]))
            if kind == "free":
                mcp = rng.choice([-1.0, 1.0]) * 0.2
                pull = rng.choice([-1.0, 1.0]) * 2.0
                segments = [(target + mcp, tension + pull, _WINDOW_STEPS)]
            else:
                depth = rng.uniform(0.22, 0.28)
                segments = [(target + depth, tension, 114), (target + depth, tension, 45),
                            (target, tension, 114), (target, tension, 102)]
        movement = sim.run_segments(segments)
        return lead, movement

    def record(self, repetitions: int = 50,
               movements: tuple[str, ...] = MOVEMENTS) -> Recording:
        """Record ``repetitions`` of each movement, in an interleaved order (free, tap, slide,
        free, ...), as one continuous stream."""
        if repetitions < 1:
            raise ValueError(f"repetitions must be >= 1, got {repetitions}")
        unknown = [m for m in movements if m not in MOVEMENTS]
        if unknown:
            raise ValueError(f"unknown movements {unknown}; choose from {', '.join(MOVEMENTS)}")
        windows, labels, reps = [], [], []
        fields: dict[str, list[float]] = {k: [] for k in ContactSummary.__dataclass_fields__}
        for r in range(repetitions):
            for kind in movements:
                lead, movement = self.perform(kind)
                simulation = self.simulation
                assert simulation.last_trace is not None
                summary = summarise_contact(simulation.last_trace, simulation.physics.dt_s)
                for name in fields:
                    fields[name].append(float(getattr(summary, name)))
                windows += [*lead, movement]
                labels += [-1] * len(lead) + [MOVEMENTS.index(kind)]
                reps += [r] * (len(lead) + 1)
        return Recording(
            surface=self.config.surface,
            mems=np.stack(windows).astype(np.float32), label=np.array(labels, dtype=np.int64),
            repetition=np.array(reps, dtype=np.int64),
            summary={k: np.array(v) for k, v in fields.items()})


def record_scripted(surface: str, repetitions: int = 50, seed: int = 0,
                    cache_dir: Path | None = None, movements: tuple[str, ...] = MOVEMENTS,
                    slide: SlideKind = "ramp") -> Recording:
    """Record (or load from ``cache_dir``) the scripted movements on ``surface``.

    Args:
        surface: a surface name.
        repetitions: repetitions of each movement.
        seed: seed of the recording.
        cache_dir: folder for cached recordings (``None``: no caching).
        movements: the movements recorded (interleaved in this order).
        slide: how the recorder slides (:class:`ScriptedRecorder`).
    """
    config = FingerConfig(surface=surface)
    identity: tuple[object, ...] = (CACHE_VERSION, config, repetitions, seed)
    if (movements, slide) != (MOVEMENTS, "ramp"):  # the default keeps its earlier key
        identity += (movements, slide)
    key = hashlib.sha1(repr(identity).encode()).hexdigest()
    path = None if cache_dir is None else Path(cache_dir) / f"{surface}-{key[:12]}.npz"
    if path is not None and path.exists():
        return Recording.load(path)
    recording = ScriptedRecorder(config, seed=seed, slide=slide).record(repetitions, movements)
    if path is not None:
        recording.save(path)
    return recording
