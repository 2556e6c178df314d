"""``tactile-rl reproduce FIGURE``: regenerate one of the paper's figures from a real run.

Each figure is a module of ``tactile_rl.trainers.experiments`` with ``add_arguments(parser)`` and
``run(args) -> int``; it writes a PNG and the JSON of its numbers. Its options are built from
:mod:`tactile_rl.trainers.options.figures`, and its module is imported only to run it: first
the folders it writes into (``--out``, ``--export-recordings``, a ``--run-dir`` it is to make;
``finger-stages --out`` is a file) are checked
(:mod:`tactile_rl.trainers.options.output_folder`), so that a figure that cannot write its
results is refused before it runs, not after.
"""

from __future__ import annotations

import argparse
import importlib

from tactile_rl.trainers.options.figures import FIGURE_ARGUMENTS
from tactile_rl.trainers.options.output_folder import check_output_file, check_output_folder

FIGURES: dict[str, tuple[str, str]] = {
    "fig3": ("tactile_rl.trainers.experiments.fig3",
             "Fig. 3: each module's reward, greedy action and max Q on the chain walk"),
    "fig4": ("tactile_rl.trainers.experiments.fig4",
             "Fig. 4: intrinsic reward per inSkill, cluster boundaries, explorer episodes"),
    "fig5": ("tactile_rl.trainers.experiments.fig5",
             "Fig. 5: the goal task with and without skills learned by curiosity"),
    "fig9": ("tactile_rl.trainers.experiments.fig9",
             "Fig. 9: intrinsic reward per inSkill over episodes on the simulated finger"),
    "fig10": ("tactile_rl.trainers.experiments.fig10",
              "Fig. 10: each inSkill's cluster mean spectrum, max Q and greedy actions"),
    "finger-skills": ("tactile_rl.trainers.experiments.finger_skills",
                      "which inSkills are nearest free/tap/slide on each surface (JSON)"),
    "chain-walk-study": ("tactile_rl.trainers.experiments.chain_walk_study",
                         "the chain walk over 20 seeds: when the whole chain is reached, "
                         "the pinned choices against the literal reading "
                         "(docs/design.md#validation)"),
    "gym-study": ("tactile_rl.trainers.experiments.gym_study",
                  "curious exploration on gymnasium envs (FrozenLake 4x4 and 8x8, CliffWalking)"),
    "env-reward": ("tactile_rl.trainers.experiments.env_reward_study",
                   "skills reused on gymnasium envs' own tasks (FrozenLake 8x8, CliffWalking, "
                   "Taxi) against learning from scratch"),
    "exploration-study": ("tactile_rl.trainers.experiments.exploration_study",
                          "how well curiosity explores: coverage and skill payoff against "
                          "explorer only, random primitives and a count-based explorer on "
                          "seven envs"),
    "fig6": ("tactile_rl.trainers.experiments.fig6",
             "Fig. 6: mean MEMS spectra per movement and surface (simulated finger)"),
    "fig7": ("tactile_rl.trainers.experiments.fig7",
             "Fig. 7: k-means (k = 3, 4, 5) free/tap/slide accuracy per surface"),
    "fig11": ("tactile_rl.trainers.experiments.fig11",
              "Fig. 11: 10-means accuracy over 7 classes, with the confusion matrix"),
    "pretrained": ("tactile_rl.trainers.experiments.pretrained",
                   "the released skill sets in checkpoints/pretrained (--check compares)"),
    "finger-stages": ("tactile_rl.trainers.experiments.finger_stages",
                      "a scripted finger episode hashed stage by stage (--compare names the "
                      "first stage another machine differs in)"),
    "fig12": ("tactile_rl.trainers.experiments.fig12",
              "Fig. 12: surface classification with and without saved skills (finger)"),
    "finger": ("tactile_rl.trainers.experiments.finger_picture",
               "a drawing of the simulated finger in its three movements (docs/finger.png)"),
}
"""figure name -> (module, one-line help)."""
OUT_IS_A_FILE = ("finger-stages",)
"""The figures whose ``--out`` is a file (the stage-hash record), not a folder."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The figures, each with its options (:mod:`tactile_rl.trainers.options.figures`: light,
    so that no figure module is imported before the command line has parsed)."""
    figures = parser.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    for name, (_, help_text) in FIGURES.items():
        FIGURE_ARGUMENTS[name](figures.add_parser(name, help=help_text, description=help_text))


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before the figure runs, an output it could not write (one line, the option and
    the folder). ``pretrained --check`` only reads ``--out``."""
    out = getattr(args, "out", None)
    if out is not None and not getattr(args, "check", False):
        if args.figure in OUT_IS_A_FILE:
            check_output_file(out, "--out")
        else:
            check_output_folder(out, "--out")
    export = getattr(args, "export_recordings", None)
    if export is not None:
        check_output_folder(export, "--export-recordings")
    run_dir = getattr(args, "run_dir", None)  # fig3, fig4, fig9, fig10: made if absent
    if run_dir is not None and not run_dir.is_dir():
        check_output_folder(run_dir, "--run-dir")


def run(args: argparse.Namespace) -> int:
    check_outputs(args)
    module = importlib.import_module(FIGURES[args.figure][0])
    return int(module.run(args))
