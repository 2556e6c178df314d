"""Gymnasium envs as the agent's worlds (``--env gym:<ID>``): discrete observations as they
are, continuous (Box) ones through a state abstraction (docs/continuous-envs.md).

:mod:`tactile_rl.envs.gym.config` is light (standard library only); :func:`build_gym`
(:mod:`tactile_rl.envs.gym.world`) imports torch, TorchRL and gymnasium.
"""
