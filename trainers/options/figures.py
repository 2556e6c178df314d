"""The options of ``tactile-rl reproduce``'s figures, built from light modules only:
``tactile-rl reproduce FIGURE --help`` and its argument errors answer without importing
torch. ``FIGURE_ARGUMENTS`` gives each figure's ``add_arguments``; the figures themselves are
the modules of :mod:`tactile_rl.trainers.experiments`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from tactile_rl.config import PROGRESS_FORMS, ModelConfig
from tactile_rl.envs.finger.surface_names import SURFACE_NAMES as SURFACES
from tactile_rl.trainers.experiments.releases import RELEASE_DIR, releases
from tactile_rl.trainers.locations import RELEASED_SKILLS, RUNS_ROOT
from tactile_rl.trainers.options.executor import add_executor_arguments
from tactile_rl.trainers.options.exploit import RECORDINGS_CACHE, SLIDE_REFERENCES
from tactile_rl.trainers.options.explore import QUICK_CALIBRATION_REPETITIONS
from tactile_rl.trainers.options.values import integer_at_least, positive_number, unit_interval

COUNT = integer_at_least(1)
"""The type of a count of runs, episodes, repeats, repetitions, inSkills or clusters."""
SEED = integer_at_least(0)
"""The type of a seed (and of a count of extra seeds)."""


def add_chain_walk_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--inskills", type=COUNT, default=4)
    parser.add_argument("--episodes", type=COUNT, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="20 episodes, for tests")
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="the exploration run to plot (made if it does not exist yet)")
    parser.add_argument("--out", type=Path, default=Path("figures"))


FINGER_RUN_QUICK_EPISODES = 6
"""Episodes of a ``--quick`` figure run (seconds, for tests)."""


def add_finger_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--surface", default="coarse-textile",
                        help="grating320, grating480, paper, fine-textile, coarse-textile")
    parser.add_argument("--inskills", type=COUNT, default=5)
    parser.add_argument("--episodes", type=COUNT, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--abstractor", default="kmeans", choices=("kmeans", "autoencoder"))
    parser.add_argument("--quick", action="store_true",
                        help=f"{FINGER_RUN_QUICK_EPISODES} episodes and a "
                             f"{QUICK_CALIBRATION_REPETITIONS}-repetition calibration, for tests")
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="a finished finger exploration run to plot (made if absent)")
    parser.add_argument("--out", type=Path, default=Path("figures"))


def add_finger_data_arguments(parser: argparse.ArgumentParser, repetitions: int = 50) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="a tiny budget (4 repetitions) that runs in seconds, for tests")
    parser.add_argument("--repetitions", type=COUNT, default=repetitions,
                        help="scripted repetitions of each movement per surface")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("figures"),
                        help="folder for the PNG and JSON")
    parser.add_argument("--cache", type=Path, default=RECORDINGS_CACHE,
                        help="folder for cached recordings")
    parser.add_argument("--no-cache", action="store_true", help="record afresh, keep nothing")


def fig3_arguments(parser: argparse.ArgumentParser) -> None:
    add_chain_walk_run_arguments(parser)


def fig4_arguments(parser: argparse.ArgumentParser) -> None:
    add_chain_walk_run_arguments(parser)


def fig5_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=COUNT, default=500)
    parser.add_argument("--quick", action="store_true",
                        help="3 repeats, 10 pretraining episodes, 5 task episodes (for tests)")
    parser.add_argument("--task-epsilon", type=unit_interval, default=0.1,
                        help="epsilon of every module in the task (the paper: 0.1)")
    parser.add_argument("--epsilon-actions", choices=("all", "primitives"), default="all",
                        help="what an epsilon draw of the task picks from: all of a module's "
                             "available actions (the paper's literal reading) or only its "
                             "primitives")
    add_executor_arguments(parser)
    parser.add_argument("--resume", action="store_true",
                        help="reuse the units finished in <out>/<name>.units (the same "
                             "settings) and run only the rest")
    parser.add_argument("--out", type=Path, default=Path("figures"))


def fig9_arguments(parser: argparse.ArgumentParser) -> None:
    add_finger_run_arguments(parser)


def fig10_arguments(parser: argparse.ArgumentParser) -> None:
    add_finger_run_arguments(parser)


def finger_skills_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=COUNT, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seeds", type=SEED, nargs="+", default=None,
                        help="several seeds, summarised together (default: --seed alone)")
    parser.add_argument("--surfaces", nargs="+", default=list(SURFACES))
    parser.add_argument("--calibration-repetitions", type=COUNT, default=20)
    parser.add_argument("--progress", default=ModelConfig().progress, choices=PROGRESS_FORMS,
                        help="the inSkills' progress form (docs/design.md#progress); "
                             "default: the finger's")
    parser.add_argument("--abstractor", default="kmeans", choices=("kmeans", "autoencoder"),
                        help="the abstractor clustering the spectra (default: k-means)")
    parser.add_argument("--root", type=Path, default=RUNS_ROOT)
    parser.add_argument("--out", type=Path, default=Path("figures"))


def chain_walk_study_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=COUNT, default=20)
    parser.add_argument("--extra-seeds", type=SEED, default=5, help="seeds for k = 7 and 10")
    parser.add_argument("--episodes", type=COUNT, default=200)
    parser.add_argument("--progress", default=ModelConfig().progress, choices=PROGRESS_FORMS,
                        help="the pinned reading's progress form (docs/design.md#progress; "
                             "default max); "
                             "with another form the literal reading is not run")
    add_executor_arguments(parser)
    parser.add_argument("--resume", action="store_true",
                        help="reuse the runs finished in <out>/<name>.units (the same "
                             "settings) and run only the rest")
    parser.add_argument("--out", type=Path, default=Path("figures"))


GYM_ENVS = ("FrozenLake-v1", "FrozenLake8x8-v1", "CliffWalking-v1")
"""FrozenLake's 4x4 and 8x8 maps (slippery: a move goes sideways 2/3 of the time) and the
cliff walk (deterministic; stepping into the cliff returns to the start)."""


def gym_study_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", nargs="+", default=list(GYM_ENVS), metavar="ID")
    parser.add_argument("--seeds", nargs="+", type=SEED, default=[0, 1, 2])
    parser.add_argument("--episodes", type=COUNT, default=200)
    parser.add_argument("--inskills", type=COUNT, default=4)
    parser.add_argument("--quick", action="store_true", help="one env, one seed, 5 episodes")
    parser.add_argument("--out", type=Path, default=Path("figures"))


ENV_REWARD_ENVS = ("FrozenLake-v1,map_name=8x8", "FrozenLake-v1,map_name=8x8,is_slippery=false",
                   "CliffWalking-v1", "Taxi-v4")
"""``reproduce env-reward``'s envs: ``ID[,KEY=VALUE...]`` (the options as ``--env-option``)."""


def env_reward_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", nargs="+", default=list(ENV_REWARD_ENVS), metavar="ID",
                        help="gymnasium envs, each ID[,KEY=VALUE...] (default: "
                             f"{' '.join(ENV_REWARD_ENVS)})")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per env (default: 10)")
    parser.add_argument("--explore-episodes", type=int, default=100,
                        help="curious exploration before the task (default: 100)")
    parser.add_argument("--episodes", type=int, default=30,
                        help="task episodes per agent (default: 30)")
    parser.add_argument("--inskills", type=int, default=4)
    parser.add_argument("--tau-e", type=int, default=100,
                        help="primitive steps per episode (default: 100)")
    parser.add_argument("--quick", action="store_true",
                        help="the first env, 2 seeds, 3 exploration and 3 task episodes")
    parser.add_argument("--resume", action="store_true", help="keep the units already run")
    parser.add_argument("--out", type=Path, default=Path("figures"))
    add_executor_arguments(parser)


STUDY_ENVS: dict[str, int] = {"chain-walk-20": 100, "chain-walk-30-reverse": 150,
                              "FrozenLake-8x8": 200, "CliffWalking": 150, "Taxi": 300,
                              "MountainCar-16": 100, "finger": 60}
"""``reproduce exploration-study``'s envs and their exploration episodes (the default size)."""
STUDY_QUICK_ENVS = ("chain-walk-20", "FrozenLake-8x8")
"""``--quick``'s envs: a chain walk (coverage only) and an env with a goal (the task too)."""


def exploration_study_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--envs", nargs="+", default=list(STUDY_ENVS), choices=list(STUDY_ENVS),
                        metavar="ENV", help=f"default: all of {', '.join(STUDY_ENVS)}")
    parser.add_argument("--seeds", type=integer_at_least(2), default=10,
                        help="seeds per env and agent (default: 10)")
    parser.add_argument("--episodes-scale", type=positive_number, default=1.0, metavar="X",
                        help="every env's exploration episodes times X (default 1: "
                             + ", ".join(f"{name} {n}" for name, n in STUDY_ENVS.items()) + ")")
    parser.add_argument("--large-k", type=integer_at_least(5), default=8,
                        help="the inSkills of the larger curious agent (default: 8)")
    parser.add_argument("--count-bonus", type=positive_number, default=1.0, metavar="BETA",
                        help="beta of the count-based explorer's bonus beta / sqrt(n(s, a)) "
                             "(default: 1)")
    parser.add_argument("--task-episodes", type=integer_at_least(10), default=30,
                        help="episodes of the env's own task per agent (default: 30)")
    parser.add_argument("--task-tau-e", type=COUNT, default=100,
                        help="primitive steps per task episode (default: 100)")
    parser.add_argument("--quick", action="store_true",
                        help=f"{' and '.join(STUDY_QUICK_ENVS)}, 2 seeds, 4 exploration and "
                             f"10 task episodes of 25 steps")
    parser.add_argument("--resume", action="store_true", help="keep the units already run")
    parser.add_argument("--out", type=Path, default=Path("figures"))
    add_executor_arguments(parser)


def fig6_arguments(parser: argparse.ArgumentParser) -> None:
    add_finger_data_arguments(parser)
    parser.add_argument("--export-recordings", type=Path, default=None, metavar="DIR",
                        help="also write each scripted movement window as a recording file "
                             "under DIR/<movement>/ (for tactile-rl cluster)")
    parser.add_argument("--export-format", default=".csv", choices=(".csv", ".npz"))


FIG7_KS = (3, 4, 5)


def fig7_arguments(parser: argparse.ArgumentParser) -> None:
    add_finger_data_arguments(parser)


FIG11_K = 10
"""The paper's number of clusters (the confusion matrix's)."""
FIG11_KS = (7, 10, 15)
FIG11_PROTOCOLS = ("all", "balanced")


def fig11_arguments(parser: argparse.ArgumentParser) -> None:
    add_finger_data_arguments(parser)
    parser.add_argument("--protocol", default="all", choices=FIG11_PROTOCOLS,
                        help="all windows, as the paper (default), or as many free and tap "
                             "windows as slides of one surface")
    parser.add_argument("--k", type=COUNT, nargs="+", default=list(FIG11_KS),
                        help=f"cluster counts whose accuracy is reported (default: {FIG11_KS}); "
                             f"the confusion matrix is at k = {FIG11_K}")


def pretrained_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--only", action="append", choices=list(releases()), metavar="NAME",
                        help=f"make only this skill set (repeatable): "
                             f"{', '.join(releases())}")
    parser.add_argument("--out", type=Path, default=RELEASE_DIR,
                        help="where to write the files (default: the tracked folder)")
    parser.add_argument("--check", action="store_true",
                        help="regenerate into a temporary folder and compare with the files "
                             "in --out: bit-exact, behaviourally equal or different; exit 1 "
                             "if any is different")
    parser.add_argument("--resume", action="store_true",
                        help="skip the files an earlier run of this command wrote into --out "
                             "that are unchanged (not with --check)")
    add_executor_arguments(parser)


FINGER_STAGES_RECORD = RELEASED_SKILLS / "finger-stages.json"
"""The tracked stage-hash record of ``reproduce finger-stages``, beside the skill sets."""


def finger_stages_arguments(parser: argparse.ArgumentParser) -> None:
    record = FINGER_STAGES_RECORD.name
    parser.add_argument("--out", type=Path, default=None,
                        help=f"add this machine's entry to that record file, replacing an "
                             f"entry of the same platform (the tracked record is "
                             f"{record} beside the skill sets)")
    parser.add_argument("--arrays", type=Path, default=None, metavar="FILE.npz",
                        help="also save every stage's arrays (about 6 MB), to measure how "
                             "large a difference between two machines is")
    parser.add_argument("--compare", type=Path, default=None, metavar="FILE",
                        help=f"name, for every platform in that record file (default: "
                             f"{record}), the first stage where this machine differs")


FIG12_WITH_SKILLS = "saved skills"
FIG12_UNTRAINED = "untrained inSkills"
FIG12_AGENT_OPTIONS = {"saved-skills": FIG12_WITH_SKILLS, "untrained": FIG12_UNTRAINED,
                 "primitives": "primitives only", "primitives-explorer": "primitives + explorer"}
"""``--agents`` names -> agents (a subset runs only those; the others can be added later with
``--resume``, since the runs of each agent are kept apart)."""
FIG12_SKILLS_DIR = RELEASED_SKILLS
FIG12_MIN_REPEATS_PER_SURFACE = 10
"""Per-surface differences are claimed only from this many repeats on each surface."""


def fig12_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--skills-dir", type=Path, default=FIG12_SKILLS_DIR,
                        help="folder of finger-<surface>.pt skill sets (default: the released "
                             "ones, made by `tactile-rl reproduce pretrained`)")
    parser.add_argument("--surfaces", nargs="+", default=None,
                        help="a subset of the five surfaces (default: all)")
    parser.add_argument("--repeats", type=COUNT, default=10,
                        help=f"repeats per agent and surface (per-surface claims need "
                             f">= {FIG12_MIN_REPEATS_PER_SURFACE})")
    parser.add_argument("--episodes", type=COUNT, default=30)
    parser.add_argument("--seed", type=int, default=12_000, help="task seed of repeat 0")
    parser.add_argument("--task-epsilon", type=unit_interval, default=0.1,
                        help="epsilon of every module in the task (the paper keeps it on)")
    parser.add_argument("--slide-references", default="primitive", choices=SLIDE_REFERENCES,
                        help="slide references from the finger's own primitives (default) or "
                             "the scripted ramp (the paper's previously recorded slides)")
    parser.add_argument("--epsilon-actions", choices=("all", "primitives"), default="all",
                        help="what an epsilon draw picks from: all of a module's available "
                             "actions (the paper's literal reading) or only its primitives")
    parser.add_argument("--agents", nargs="+", choices=list(FIG12_AGENT_OPTIONS), default=None,
                        help="run only these agents (default: all four)")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the finished runs in <out>/<name>.units (the same settings)")
    parser.add_argument("--quick", action="store_true",
                        help="1 repeat, 3 episodes, one process (for tests)")
    add_executor_arguments(parser)
    parser.add_argument("--cache", type=Path, default=RECORDINGS_CACHE,
                        help="folder of cached scripted recordings (the references)")
    parser.add_argument("--no-cache", action="store_true", help="record the references afresh")
    parser.add_argument("--out", type=Path, default=Path("figures"))


def finger_picture_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder for the PNG")
    parser.add_argument("--surface", default="grating480")
    parser.add_argument("--seed", type=int, default=0)


FIGURE_ARGUMENTS: dict[str, Callable[[argparse.ArgumentParser], None]] = {
    "fig3": fig3_arguments,
    "fig4": fig4_arguments,
    "fig5": fig5_arguments,
    "fig9": fig9_arguments,
    "fig10": fig10_arguments,
    "finger-skills": finger_skills_arguments,
    "chain-walk-study": chain_walk_study_arguments,
    "exploration-study": exploration_study_arguments,
    "gym-study": gym_study_arguments,
    "env-reward": env_reward_arguments,
    "fig6": fig6_arguments,
    "fig7": fig7_arguments,
    "fig11": fig11_arguments,
    "pretrained": pretrained_arguments,
    "finger-stages": finger_stages_arguments,
    "fig12": fig12_arguments,
    "finger": finger_picture_arguments,
}
"""figure name -> its options."""
