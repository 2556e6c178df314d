"""The agent's configuration: Table 1's learning parameters and the execution choices.

The defaults pin down what the paper leaves open as docs/design.md#algorithm describes; each choice
has its literal reading as an alternative (``literal()``), so the comparison can be rerun.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from tactile_rl.config import ModelConfig, check_choice, check_unit_interval

ExSkillActions = Literal["primitives", "primitives+explorer", "primitives+explorer+inskills"]
EX_SKILL_ACTIONS: tuple[str, ...] = ("primitives", "primitives+explorer",
                                     "primitives+explorer+inskills")
EpsilonActions = Literal["all", "primitives"]
EPSILON_ACTIONS: tuple[str, ...] = ("all", "primitives")
ExSkillGoal = Literal["positive-reward", "termination"]
EX_SKILL_GOALS: tuple[str, ...] = ("positive-reward", "termination")
ExplorerReward = Literal["novelty", "count-bonus", "none"]
EXPLORER_REWARDS: tuple[str, ...] = ("novelty", "count-bonus", "none")


@dataclass(frozen=True)
class AgentConfig:
    """Parameters of the curious agent (paper section 2.1, Table 1; docs/design.md#parameters)."""

    k: int = 4
    """Number of inSkills (= abstractor clusters); 0 for an agent without inSkills (the
    paper's "no modules" and "explorer only" agents of section 3.1.3)."""
    epsilon: float = 0.1
    """epsilon-greedy exploration rate (section 2.1.3)."""
    gamma: float = 0.95
    """Discount factor."""
    r_x: float = 0.1
    """The progressor's fixed reward for calling the explorer (0.1 chain walk, 0.2 finger)."""
    tau_e: int = 25
    """Episode length in primitive steps."""
    tau_z: int = 25
    """Maximum primitive steps of a module call (its callees' steps included)."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The Markov model's update weights."""
    caller_cuts_callee: bool = False
    """Literal reading: a caller whose condition occurs during a call cuts the callee at once.
    Default (docs/design.md#call-stack): calls are atomic and the caller checks its condition on
    return."""
    progressor_reward_per_step: bool = True
    """The progressor's reward is a rate paid on every primitive step of the call
    (docs/design.md#reward-scale). False: paid once per call (literal reading)."""
    explorer_optimism: bool = True
    """An untried primitive counts as a step to an unvisited state for the explorer (reward
    1, termination 1; docs/design.md#explorer-optimism). False: no optimism (literal reading)."""
    ex_skill_actions: ExSkillActions = "primitives"
    """The exSkill's static action set (task mode)."""
    ex_skill_epsilon: float = 0.1
    """epsilon of every module during the task phase (the paper keeps epsilon-greedy on)."""
    share_external_reward: bool = False
    """Section 3.2.3: an inSkill also earns the external reward of the transitions it executes
    (its own primitive steps and its calls of other modules), so the inSkills that were on the
    call stack when the reward came are adjusted to the task. Off: inSkills see only their
    clusters (the chain walk's goal task, Fig. 5). Termination is unchanged either way."""
    epsilon_actions: EpsilonActions = "all"
    """What an epsilon draw picks from (section 2.1.3): ``all``, the module's whole available
    action set (the paper's literal reading: a draw may call a module); ``primitives``, only
    its available primitives, so every module explores by "a fixed amount" of primitive steps
    (a module without primitives, the progressor, still draws among its calls)."""
    max_policy_iterations: int = 50
    """Cap on LSPI's policy-iteration steps per solve."""
    ex_skill_goal: ExSkillGoal = "positive-reward"
    """What ends an exSkill (its goal): a step with a positive external reward (the paper's
    tasks), or ``termination``, the env's own terminal state (``exploit --task env-reward``:
    the env's reward and termination as they are, e.g. FrozenLake's holes end it too)."""

    explorer_reward: ExplorerReward = "novelty"
    """The explorer's reward (docs/design.md#module-problems): ``novelty``, the paper's
    exp(-c(s')) over primitive arrivals; ``count-bonus``, a textbook count-based explorer on
    the same model and solver, beta / sqrt(n(s, a)) per decision (the bonus of MBIE-EB,
    Strehl & Littman 2008, on a task reward of 0), an untried primitive worth
    beta / (1 - gamma), the most any policy can earn; ``none``, no reward and no optimism, so
    with ``epsilon`` 0 every Q ties and the explorer picks uniformly among its actions (the
    uniformly random baseline)."""
    count_bonus: float = 1.0
    """beta of the ``count-bonus`` explorer's reward beta / sqrt(n(s, a))."""

    def __post_init__(self) -> None:
        if int(self.k) != self.k or self.k < 0:
            raise ValueError(f"k must be an integer >= 0, got {self.k!r}")
        check_unit_interval("epsilon", self.epsilon)
        check_unit_interval("ex_skill_epsilon", self.ex_skill_epsilon)
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma!r}")
        if self.r_x < 0:
            raise ValueError(f"r_x must be >= 0, got {self.r_x!r}")
        for name in ("tau_e", "tau_z", "max_policy_iterations"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        check_choice("ex_skill_actions", self.ex_skill_actions, EX_SKILL_ACTIONS)
        check_choice("epsilon_actions", self.epsilon_actions, EPSILON_ACTIONS)
        check_choice("ex_skill_goal", self.ex_skill_goal, EX_SKILL_GOALS)
        check_choice("explorer_reward", self.explorer_reward, EXPLORER_REWARDS)
        if not self.count_bonus > 0 or self.count_bonus == float("inf"):
            raise ValueError(f"count_bonus must be a finite number > 0, got {self.count_bonus!r}")

    @classmethod
    def finger(cls, **overrides: object) -> AgentConfig:
        """Table 1's tactile-platform column: k = 5, r_x = 0.2, tau_e = tau_z = 20, w_f = 0."""
        values: dict[str, object] = {"k": 5, "r_x": 0.2, "tau_e": 20, "tau_z": 20,
                                     "model": ModelConfig.finger()}
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]

    def literal(self) -> AgentConfig:
        """The literal reading of the paper that docs/design.md#validation compares against: callers
        cut callees, Eq. 10 as a plain sum, rewards paid once per call, no explorer optimism."""
        return dataclasses.replace(
            self, caller_cuts_callee=True, progressor_reward_per_step=False,
            explorer_optimism=False, model=dataclasses.replace(self.model, progress="sum"))
