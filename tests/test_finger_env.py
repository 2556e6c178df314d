"""SimulatedFingerEnv: specs, the SpectrumTransform, seeding, the plain path, errors, faults."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from tactile_rl.envs.finger.env import SimulatedFingerEnv
from tactile_rl.envs.finger.faults import FaultConfig
from tactile_rl.envs.finger.simulation import FingerConfig, FingerSimulation
from tactile_rl.transforms.spectrum import SpectrumConfig, SpectrumTransform


class SeededActions(nn.Module):
    def __init__(self, seed: int) -> None:
        super().__init__()
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return torch.randint(8, state.shape, generator=self.generator)


def _policy(seed: int) -> TensorDictModule:
    return TensorDictModule(SeededActions(seed), in_keys=["state"], out_keys=["action"])


def test_check_env_specs():
    check_env_specs(SimulatedFingerEnv(surface="paper", seed=0))


def test_env_with_spectrum_transform_rollout():
    env = TransformedEnv(SimulatedFingerEnv(surface="coarse_textile", seed=1),
                         SpectrumTransform(SpectrumConfig(channels=(8, 10, 11), log=True)))
    check_env_specs(env)
    rollout = env.rollout(6, policy=_policy(0), break_when_any_done=False)
    assert rollout["next", "spectrum"].shape == (6, 3, 63)
    assert torch.isfinite(rollout["next", "spectrum"]).all()
    assert rollout["next", "state"].min() >= 0 and rollout["next", "state"].max() < 36


def test_seeding_is_deterministic():
    def run(seed):
        return SimulatedFingerEnv(surface="grating320", seed=seed).rollout(
            5, policy=_policy(3), break_when_any_done=False)

    a, b, c = run(7), run(7), run(8)
    assert torch.equal(a["next", "mems"], b["next", "mems"])
    assert torch.equal(a["next", "encoders"], b["next", "encoders"])
    assert not torch.equal(a["encoders"][0], c["encoders"][0])


def test_state_dict_resumes_exactly_through_torch_load_weights_only():
    env = SimulatedFingerEnv(surface="fine_textile", seed=2)
    first = env.rollout(3, policy=_policy(1), break_when_any_done=False)
    buffer = io.BytesIO()
    torch.save(env.state_dict(), buffer)
    buffer.seek(0)
    saved = torch.load(buffer, weights_only=True)
    start = first["next"][-1].select("state", "encoders", "mems")
    expected = env.rollout(4, policy=_policy(5), auto_reset=False, tensordict=start.clone())
    other = SimulatedFingerEnv(surface="fine_textile", seed=99)
    other.load_state_dict(saved)
    again = other.rollout(4, policy=_policy(5), auto_reset=False, tensordict=start.clone())
    assert torch.equal(expected["next", "mems"], again["next", "mems"])


def test_plain_path_matches_the_env():
    config = FingerConfig(surface="paper")
    env = SimulatedFingerEnv(config, seed=4)
    td = env.reset()
    actions = [0, 3, 6, 1, 7, 2]
    env_out = [(td["encoders"].numpy(), int(td["state"]), td["mems"].numpy())]
    for a in actions:
        td = env.step(td.set("action", torch.tensor(a)))["next"]
        env_out.append((td["encoders"].numpy(), int(td["state"]), td["mems"].numpy()))
    sim = FingerSimulation(config, seed=4)
    plain = [sim.reset()] + [sim.step(a) for a in actions]
    for (e_enc, e_state, e_mems), (p_enc, p_state, p_mems) in zip(env_out, plain, strict=True):
        assert np.array_equal(e_enc, p_enc.astype(np.float32))
        assert e_state == p_state
        assert np.array_equal(e_mems, p_mems)  # float64, as synthesised


def test_reset_reaches_the_drawn_encoders_in_free_space():
    sim = FingerSimulation(FingerConfig(mcp_start=(0.1, 0.3), pdip_start=(0.1, 0.3)), seed=0)
    for _ in range(4):
        draw_state = sim.generator.get_state()
        encoders, state, mems = sim.reset()
        g = torch.Generator()
        g.set_state(draw_state)
        target = torch.rand(3, generator=g, dtype=torch.float64).numpy()
        assert abs(encoders[0] - (0.1 + 0.2 * target[0])) < 0.02
        assert abs(encoders[1] - (0.1 + 0.2 * target[1])) < 0.03
        assert mems.shape == (16, 125) and 0 <= state < 36


def test_unknown_surface_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown surface 'velvet'.*grating320"):
        SimulatedFingerEnv(surface="velvet")


@pytest.mark.parametrize(("field", "value"), [
    ("encoder", "wrist"), ("encoder_mode", "wobble"), ("episode_probability", 1.5),
    ("jump_probability", -0.1), ("dead_channels", (16,)),
])
def test_out_of_range_fault_option_is_a_clear_error(field, value):
    with pytest.raises(ValueError, match=field):
        FaultConfig(**{field: value})


def test_stuck_encoder_and_dead_channel():
    faults = FaultConfig(encoder="mcp", encoder_mode="stuck", dead_channels=(5,))
    env = SimulatedFingerEnv(surface="grating480", faults=faults, seed=0)
    rollout = env.rollout(4, policy=_policy(2), break_when_any_done=False)
    mcp = rollout["next", "encoders"][:, 0]
    assert torch.all(mcp == rollout["encoders"][0, 0])
    mems = rollout["next", "mems"][:, 5]
    assert torch.all(mems == mems[0, 0])


def test_jumping_encoder_reads_garbage_sometimes():
    faults = FaultConfig(encoder="pdip", encoder_mode="jump", jump_probability=1.0)
    sim = FingerSimulation(FingerConfig(faults=faults), seed=0)
    sim.reset()
    readings = [sim.step(6)[0][1] for _ in range(4)]
    truth = sim.true_encoders()[1]
    assert readings[-1] != pytest.approx(truth, abs=1e-6)
