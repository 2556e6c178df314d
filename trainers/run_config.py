"""What an exploration run is: the env (its registry entry and section), the agent, the budget.

Standard library and configs only, so the command line checks a run's options before torch
loads. ``config.json`` and the checkpoint hold :meth:`RunConfig.to_dict`: the common fields and
the sections that apply to the env (the chain walk's, the finger's, the real finger's link, or
the gym env's); :meth:`RunConfig.from_dict` reads it back, the sections of other envs at their
defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from typing import Any

from tactile_rl.agent.config import AgentConfig
from tactile_rl.config import ModelConfig
from tactile_rl.envs.chain_walk_config import ChainWalkConfig
from tactile_rl.envs.finger_world_config import FingerWorldConfig
from tactile_rl.envs.gym.config import GymConfig
from tactile_rl.envs.hardware.link import HardwareLink
from tactile_rl.trainers.config_cli import overrides_from_args
from tactile_rl.trainers.env_registry import GYM_PREFIX, SECTIONS, EnvEntry, entry_of
from tactile_rl.trainers.options.explore import QUICK_CALIBRATION_REPETITIONS, QUICK_EPISODES

LATER_AGENT_FIELDS = ("explorer_reward", "count_bonus")
"""Agent fields added after the released skill sets: a configuration holds them only when
they are not at their defaults, so that the released sets regenerate byte for byte and a run
folder made before them still resumes (:meth:`RunConfig.from_dict` fills in the defaults)."""


@dataclass(frozen=True)
class RunConfig:
    """What a run is: the env, the agent and the budget."""

    env: str = "chain-walk"
    episodes: int = 200
    seed: int = 0
    checkpoint_every: int = 50
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    chain_walk: ChainWalkConfig = dataclasses.field(default_factory=ChainWalkConfig)
    finger: FingerWorldConfig = dataclasses.field(default_factory=FingerWorldConfig)
    """The finger's world (on ``finger-hw``: its surface, channels and spectrum)."""
    hardware: HardwareLink = dataclasses.field(default_factory=HardwareLink)
    """Where the real finger is (``finger-hw``); a resume may change it."""
    gym: GymConfig | None = None
    """The gymnasium env (``gym:<ID>``): its id, constructor options, abstract states (None:
    the id of ``env`` with no options)."""
    abstractor: str = ""
    """The abstractor (the entry's ``abstractors``); empty: the env's default."""
    agents: int = 1
    """Agents run in lockstep on one batched world (``--seeds A-B``): agent b has seed
    ``seed + b`` and learns on its own, as a run of that seed alone would."""

    def __post_init__(self) -> None:
        entry = entry_of(self.env)
        if self.agents > 1 and entry.finger:
            raise ValueError(f"--seeds: --env {self.env} runs one agent (one physical or "
                             f"simulated finger); give one --seed")
        for name in ("episodes", "checkpoint_every", "agents"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got "
                                 f"{getattr(self, name)!r}")
        if self.env == "finger-hw" and not self.hardware.serial:
            raise ValueError("--env finger-hw needs --serial PATH: the motion controllers' "
                             "port (e.g. /dev/ttyUSB0), or the emulator's (`tactile-rl "
                             "emulate --serial-link PATH`)")
        if self.abstractor and self.abstractor not in entry.abstractors:
            raise ValueError(f"--abstractor must be one of "
                             f"{', '.join(a for a in entry.abstractors if a)} for --env "
                             f"{self.env}; got {self.abstractor!r}")
        if entry.name == "gym":
            env_id = self.env[len(GYM_PREFIX):]
            gym = GymConfig(id=env_id) if self.gym is None else self.gym
            if gym.id != env_id:
                gym = dataclasses.replace(gym, id=env_id)
            object.__setattr__(self, "gym", gym)

    @property
    def entry(self) -> EnvEntry:
        """The env's registry entry."""
        return entry_of(self.env)

    @property
    def family(self) -> str:
        """The env's kind: chain-walk, finger-sim, finger-hw or gym."""
        return self.entry.name

    @property
    def abstractor_kind(self) -> str:
        """The abstractor asked for (the env's default when ``abstractor`` is empty; on a gym
        env "" lets its observation space choose)."""
        return self.abstractor or self.entry.abstractors[0]

    @property
    def seeds(self) -> list[int]:
        """Each agent's seed."""
        return [self.seed + b for b in range(self.agents)]

    def default_name(self) -> str:
        if self.agents > 1:
            name = dataclasses.replace(self, agents=1).default_name()
            return f"{name.rpartition('-seed')[0]}-seeds{self.seed}-{self.seeds[-1]}"
        if self.entry.finger:
            surface = self.finger.surface.replace("_", "-")
            suffix = "" if self.abstractor_kind == "kmeans" else f"-{self.abstractor_kind}"
            return f"{self.env}-{surface}-k{self.agent.k}{suffix}-seed{self.seed}"
        env = self.env.replace(":", "-")
        suffix = ""
        if self.family == "gym" and self.gym is not None:  # what makes the env another one
            env += "".join(f"-{key}={value}" for key, value in sorted(self.gym.options.items()))
            suffix = f"-{self.abstractor}" if self.abstractor else ""
            if self.gym.abstract_states is not None:
                suffix += f"-s{self.gym.abstract_states}"
        return f"{env}-k{self.agent.k}{suffix}-seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """The common fields and the env's own sections (not the other envs'); the agent's
        :data:`LATER_AGENT_FIELDS` only when they are not at their defaults."""
        values = dataclasses.asdict(self)
        defaults = AgentConfig.__dataclass_fields__
        for name in LATER_AGENT_FIELDS:
            if values["agent"][name] == defaults[name].default:
                del values["agent"][name]
        for section in SECTIONS:
            if section not in self.entry.sections:
                del values[section]
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RunConfig:
        """Read :meth:`to_dict` back (also a file that holds every section, as runs made
        before the registry did)."""
        agent = dict(values["agent"])
        agent["model"] = ModelConfig(**agent["model"])
        sections: dict[str, Any] = {}
        if "chain_walk" in values:
            chain = dict(values["chain_walk"])
            chain["goal_states"] = tuple(chain["goal_states"])
            sections["chain_walk"] = ChainWalkConfig(**chain)
        if "finger" in values:
            finger = dict(values["finger"])
            if "channels" in finger:
                finger["channels"] = tuple(finger["channels"])
            sections["finger"] = FingerWorldConfig(**finger)
        if "hardware" in values:
            sections["hardware"] = HardwareLink(**values["hardware"])
        if values.get("gym"):
            sections["gym"] = GymConfig(**values["gym"])
        common = {key: value for key, value in values.items() if key not in SECTIONS}
        return cls(**{**common, "agent": AgentConfig(**agent), **sections})


def config_from_args(args: argparse.Namespace) -> RunConfig:
    """The run ``tactile-rl explore``'s options describe (every check before torch loads)."""
    entry = entry_of(args.env)
    finger_env = entry.finger_column
    model_overrides = overrides_from_args(args, ModelConfig)
    model = ModelConfig.finger(**model_overrides) if finger_env else ModelConfig(**model_overrides)
    k = args.inskills if args.inskills is not None else (5 if finger_env else 4)
    if k < 1:
        raise ValueError(f"--inskills must be >= 1 for curious exploration (it learns the "
                         f"inSkills), got {k}; `tactile-rl exploit --inskills 0` runs a task "
                         f"without them")
    agent_values = {"k": k, "model": model, **overrides_from_args(args, AgentConfig)}
    agent = AgentConfig.finger(**agent_values) if finger_env else AgentConfig(**agent_values)
    if args.literal:
        agent = agent.literal()
    overrides = {"chain_walk": overrides_from_args(args, ChainWalkConfig),
                 "finger": overrides_from_args(args, FingerWorldConfig),
                 "hardware": overrides_from_args(args, HardwareLink)}
    for section, given in overrides.items():
        if given and section not in entry.sections:
            flags = ", ".join("--" + name.replace("_", "-") for name in sorted(given))
            what, owner = {"chain_walk": ("chain-walk", "chain-walk"),
                           "finger": ("finger", "finger-sim"),
                           "hardware": ("real-finger", "finger-hw")}[section]
            raise ValueError(f"{flags}: {what} options, but --env is {args.env} (pass --env "
                             f"{owner})")
    simulation_only = sorted(set(overrides["finger"]) & set(FingerWorldConfig.SIMULATION_FIELDS))
    if args.env == "finger-hw" and simulation_only:
        raise ValueError(f"{', '.join(simulation_only)}: simulated-finger fields, but --env is "
                         f"finger-hw (the real finger's primitives are set by its motors' "
                         f"current limits)")
    gym = gym_section(args, entry)
    if entry.finger and args.quick:
        overrides["finger"].setdefault("calibration_repetitions", QUICK_CALIBRATION_REPETITIONS)
    episodes = args.episodes
    if episodes is None:
        episodes = QUICK_EPISODES if args.quick else entry.episodes
    every = args.checkpoint_every if args.checkpoint_every is not None else entry.checkpoint_every
    seed, agents = args.seed, 1
    if args.seeds is not None:
        if args.seed != 0:
            raise ValueError("--seed and --seeds: give one of them")
        seed, agents = args.seeds[0], len(args.seeds)
    return RunConfig(env=args.env, episodes=episodes, seed=seed, agents=agents,
                     checkpoint_every=every,
                     agent=agent, chain_walk=ChainWalkConfig(**overrides["chain_walk"]),
                     finger=FingerWorldConfig(**overrides["finger"]),
                     hardware=HardwareLink(**overrides["hardware"]), gym=gym,
                     abstractor=args.abstractor or "")


def gym_section(args: argparse.Namespace, entry: EnvEntry) -> GymConfig | None:
    """The gym section the options describe; the gym options refused on another env."""
    from tactile_rl.trainers.options.gym import GYM_OPTIONS, gym_config_from_args

    if entry.name == "gym":
        return gym_config_from_args(args.env[len(GYM_PREFIX):], args)
    given = [option for option, default in GYM_OPTIONS.items()
             if getattr(args, option.lstrip("-").replace("-", "_"), default) not in (default, [])]
    if given:
        raise ValueError(f"{', '.join(given)}: gym options, but --env is {args.env} (pass "
                         f"--env gym:<ID>)")
    return None
