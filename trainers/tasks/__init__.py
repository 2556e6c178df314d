"""The tasks ``tactile-rl exploit`` learns with saved skills, as plug-ins of one interface.

A task (:class:`tactile_rl.trainers.tasks.base.Task`) says which env it runs on, builds the
task agent (the skill set's modules plus an exSkill) and its world, and writes its metrics and
summary. Three tasks:

* ``chain-goal`` (:mod:`.chain_goal`): the paper's goal on the chain walk (section 3.1.3);
* ``classify-surface`` (:mod:`.classify_surface`): the finger's surface task (3.2.3);
* ``env-reward`` (:mod:`.env_reward`): any env's own reward and termination.
"""

from __future__ import annotations

import importlib

from tactile_rl.trainers.tasks.base import Task

TASK_MODULES = {"chain-goal": "chain_goal", "classify-surface": "classify_surface",
                "env-reward": "env_reward"}


def task_of(name: str) -> Task:
    """The task named ``name`` (``--task``)."""
    if name not in TASK_MODULES:
        raise ValueError(f"--task must be one of {', '.join(TASK_MODULES)}; got {name!r}")
    module = importlib.import_module(f"tactile_rl.trainers.tasks.{TASK_MODULES[name]}")
    task: Task = module.TASK
    return task
