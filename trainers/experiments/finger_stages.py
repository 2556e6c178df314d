"""``tactile-rl reproduce finger-stages``: a short scripted finger episode, hashed stage by stage.

The finger's observations pass through a chain of stages, each computed by different code:

1. ``physics``: MuJoCo's rollout of each ramp (every sensor of the model at every physics
   step: contact forces and point, the MEMS site's pose and velocity, joints, tendon);
2. ``mechanics``: the skin's load on each MEMS sensor at 4560 Hz (numpy: interpolation, the
   Hertz patch's ``exp``, the skin texture, micro-slip noise);
3. ``decimated``: the 241-tap anti-aliasing FIR at every 12th sample (a numpy matrix-vector
   product, i.e. BLAS);
4. ``mems``: the 16 channels in mV after the piezoresistors, drift, hum (``sin``), noise and
   the 24-bit quantisation;
5. ``filtered``: the 0.5 Hz high-pass and 50 Hz notch of the 3 channels the finger keeps
   (torch, float64 block matrix products);
6. ``spectrum``: Hann window, ``torch.fft.rfft`` magnitude in dB, float32 (what the
   abstractor clusters);
7. ``cluster``: k-means (k = 3, seeded) on the episode's spectra: the labels and the means.

:func:`record_stages` runs the episode (seed 0 on paper, the fixed primitives ``SCRIPT``)
and returns every stage's arrays window by window; :func:`stage_hashes` turns them into a
SHA-256 per stage and window, plus a few sums per stage (to size a difference across
machines, where the hashes alone say only *that* something differs). The tracked record is
``checkpoints/pretrained/finger-stages.json`` (:data:`RECORD`): one entry per platform it was
made on (CPU model and flags, library versions); ``--out`` adds this machine's.

Two levels, as ``tests/test_finger_stages.py`` checks them: on a machine whose platform has
an entry every hash must match it (bits: a code change that alters a stage is caught at the
stage it alters); on another platform the sums must agree to ``CROSS_MACHINE_RTOL`` (a
tolerance: float rounding may differ, the signal may not). Without ``--out`` the command
names, for every entry of the record, the first stage and window in which this machine
differs from it.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from tactile_rl.abstractors.lloyd import fit_from_scratch
from tactile_rl.envs.finger.physics import PhysicsTrace
from tactile_rl.envs.finger.simulation import FingerConfig, FingerSimulation
from tactile_rl.threads import one_thread_for_small_work
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.options.figures import FINGER_STAGES_RECORD
from tactile_rl.trainers.options.figures import finger_stages_arguments as add_arguments
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform

STAGES = ("physics", "mechanics", "decimated", "mems", "filtered", "spectrum", "cluster")
"""The stages in the order the signal passes them."""
SCRIPT = (6, 2, 2, 0, 5, 5, 1, 3, 4, 7)
"""The episode's primitives after the reset (pull, flex, flex, flex+pull, extend, extend,
flex+release, extend+pull, extend+release, release): it touches, presses and slides."""
SURFACE, SEED, CHANNELS, CLUSTERS = "paper", 0, (8, 9, 10), 3
RECORD = FINGER_STAGES_RECORD
CROSS_MACHINE_RTOL = 1e-6
"""Relative tolerance of a stage's sums across machines: float64 rounding differences of a
short episode stay far below it (measured: docs/pretrained.md), a changed signal does not."""
PACKAGES = ("numpy", "scipy", "torch", "mujoco")

Stages = dict[str, list[NDArray[Any]]]


def _trace_array(trace: PhysicsTrace) -> NDArray[np.float64]:
    """``[n, 28]`` every field of a physics trace side by side."""
    columns = [np.asarray(getattr(trace, name), dtype=np.float64).reshape(len(trace.tendon_m), -1)
               for name in PhysicsTrace.__dataclass_fields__]
    return np.concatenate(columns, axis=1)


def record_stages(surface: str = SURFACE, seed: int = SEED,
                  script: tuple[int, ...] = SCRIPT) -> Stages:
    """Run the scripted episode; every stage's arrays, one entry per window (the reset's
    positioning first, then one per primitive of ``script``; ``cluster`` has one entry)."""
    simulation = FingerSimulation(FingerConfig(surface=surface), seed=seed)
    seen: dict[str, list[NDArray[Any]]] = {name: [] for name in ("physics", "mechanics",
                                                                  "decimated")}
    ramp, mechanics, decimate = (simulation.physics.ramp, simulation.sensor.mechanics,
                                 simulation.sensor._decimate)

    def ramp_tap(mcp_target_rad: float, tension_n: float, n_steps: int) -> PhysicsTrace:
        trace = ramp(mcp_target_rad, tension_n, n_steps)
        seen["physics"].append(_trace_array(trace))
        return trace

    def mechanics_tap(trace: PhysicsTrace) -> NDArray[np.float64]:
        out = mechanics(trace)
        seen["mechanics"].append(out.copy())
        return out

    def decimate_tap(mech: NDArray[np.float64]) -> NDArray[np.float64]:
        out = decimate(mech)
        seen["decimated"].append(out.copy())
        return out

    # Instance attributes shadow the methods: the simulation runs as ever, the taps only copy.
    simulation.physics.ramp = ramp_tap  # type: ignore[method-assign]
    simulation.sensor.mechanics = mechanics_tap  # type: ignore[method-assign]
    simulation.sensor._decimate = decimate_tap  # type: ignore[method-assign]
    stages: Stages = {name: [] for name in STAGES}

    def window_done(mems: NDArray[np.float64]) -> None:
        for name in ("physics", "mechanics", "decimated"):
            stages[name].append(np.concatenate(seen[name], axis=-2 if name == "physics" else -1))
            seen[name].clear()
        stages["mems"].append(mems)

    simulation.reset()
    assert simulation.last_positioning is not None
    window_done(simulation.last_positioning)
    for action in script:
        window_done(simulation.step(action)[2])
    transform = SpectrumTransform(SpectrumConfig(channels=CHANNELS, flatten=True))
    # As the spectrum transform itself does: at 2 intra-op threads torch splits the filter's
    # matrix products otherwise, and the filtered signal's last bits change (measured).
    one_thread_for_small_work(stages["mems"][0].size)
    spectra = []
    for mems in stages["mems"]:
        for start in range(0, mems.shape[1], 125):  # the positioning is two windows
            filtered = transform.filter(torch.from_numpy(mems[:, start:start + 125].copy()))
            stages["filtered"].append(filtered.numpy())
            spectra.append(transform._features(filtered))
            stages["spectrum"].append(spectra[-1].numpy())
    fit = fit_from_scratch(torch.stack(spectra).to(torch.float64), CLUSTERS,
                           torch.Generator().manual_seed(seed))
    stages["cluster"].append(np.concatenate([fit.labels.numpy().astype(np.float64),
                                             fit.means.numpy().reshape(-1)]))
    return stages


def array_hash(array: NDArray[Any]) -> str:
    """SHA-256 of an array's dtype, shape and bytes (16 hex digits)."""
    array = np.ascontiguousarray(array)
    digest = hashlib.sha256(f"{array.dtype.str}{array.shape}".encode())
    digest.update(array.tobytes())
    return digest.hexdigest()[:16]


def stage_hashes(stages: Stages) -> dict[str, dict[str, Any]]:
    """Per stage: the hash of each window, and the sum and the sum of magnitudes over all of
    them (float64, to size a difference)."""
    out = {}
    for name in STAGES:
        arrays = stages[name]
        flat = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1) for a in arrays])
        out[name] = {"windows": [array_hash(a) for a in arrays],
                     "sum": float(np.sum(flat)), "abs_sum": float(np.sum(np.abs(flat)))}
    return out


def platform_fingerprint() -> dict[str, Any]:
    """What decides the bits: the CPU model and flags that matter, the libraries' versions."""
    model, flags = "", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and not model:
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return {"cpu": model or platform.processor(), "machine": platform.machine(),
            "avx512f": "avx512f" in flags, "avx2": "avx2" in flags,
            "python": platform.python_version(),
            **{name: importlib.metadata.version(name) for name in PACKAGES}}


EPISODE = {"surface": SURFACE, "seed": SEED, "script": list(SCRIPT), "channels": list(CHANNELS),
           "clusters": CLUSTERS}
"""What the record's episode is (a record of another episode is refused)."""


def make_record(stages: Stages | None = None) -> dict[str, Any]:
    """This machine's entry of the record: its platform and the hashes of ``stages``
    (default: recorded now)."""
    stages = stages if stages is not None else record_stages()
    return {"platform": platform_fingerprint(), "stages": stage_hashes(stages)}


def read_record(path: Path) -> list[dict[str, Any]]:
    """The entries (one per platform) of a record file."""
    record = json.loads(path.read_text())
    if record.get("episode") != EPISODE:
        raise ValueError(f"{path} records another episode than this version's ({EPISODE})")
    return list(record["platforms"])


def entry_of_this_platform(entries: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The entry made on a platform like this one, if any."""
    here = platform_fingerprint()
    return next((entry for entry in entries if entry["platform"] == here), None)


def with_entry(entries: list[dict[str, Any]], entry: dict[str, Any]) -> dict[str, Any]:
    """The record with ``entry`` replacing the one of its platform (or added)."""
    kept = [e for e in entries if e["platform"] != entry["platform"]]
    return {"episode": EPISODE, "platforms": [*kept, entry]}


def first_difference(record: dict[str, Any], other: dict[str, Any]) -> str | None:
    """The first stage (in signal order) and window where two entries' hashes differ, with
    the relative difference of that stage's sums; None when every hash matches."""
    for name in STAGES:
        a, b = record["stages"][name], other["stages"][name]
        for window, (x, y) in enumerate(zip(a["windows"], b["windows"], strict=True)):
            if x != y:
                scale = max(abs(a["abs_sum"]), 1e-300)
                return (f"{name}, window {window}: sums differ by "
                        f"{abs(a['sum'] - b['sum']) / scale:.3g} of the sum of magnitudes")
    return None


def describe(platform_entry: dict[str, Any]) -> str:
    p = platform_entry
    return (f"{p['cpu']} (avx512f {p['avx512f']}), numpy {p['numpy']}, scipy {p['scipy']}, "
            f"torch {p['torch']}, mujoco {p['mujoco']}")


def beyond_tolerance(record: dict[str, Any], other: dict[str, Any],
                     rtol: float = CROSS_MACHINE_RTOL) -> str | None:
    """The first stage whose sums differ between two entries by more than ``rtol`` of the
    sum of magnitudes (the cross-machine level); None when every stage is within it."""
    for name in STAGES:
        a, b = record["stages"][name], other["stages"][name]
        scale = max(abs(a["abs_sum"]), 1e-300)
        for key in ("sum", "abs_sum"):
            if abs(a[key] - b[key]) > rtol * scale:
                return f"{name}: {key} differs by {abs(a[key] - b[key]) / scale:.3g}"
    return None


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(1)
    compare = args.compare if args.compare is not None else (RECORD if args.out is None
                                                             else None)
    if compare is not None and not compare.is_file():
        raise ValueError(f"--compare: no record at {compare}")
    old = read_record(args.out) if args.out is not None and args.out.is_file() else []
    entries = read_record(compare) if compare is not None else []
    stages = record_stages()
    entry = make_record(stages)
    if args.arrays is not None:
        arrays: dict[str, Any] = {f"{name}_{i}": array for name in STAGES
                                  for i, array in enumerate(stages[name])}
        np.savez_compressed(args.arrays, **arrays)
    if args.out is not None:
        tmp = args.out.with_name(args.out.name + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(with_entry(old, entry), indent=1) + "\n")
        tmp.replace(args.out)
        print(f"wrote this machine's entry ({describe(entry['platform'])}) to {args.out}")
    for other in entries:
        where, beyond = first_difference(other, entry), beyond_tolerance(other, entry)
        print(f"{describe(other['platform'])}: "
              + ("every stage matches bit for bit" if where is None
                 else f"first difference: {where}; "
                 + (f"beyond the cross-machine tolerance: {beyond}" if beyond
                    else f"every stage within the cross-machine tolerance "
                         f"({CROSS_MACHINE_RTOL:g})")))
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
