"""Compiled (numba) loops for the per-episode work that dominates long experiments.

The agent's end-of-episode work is many small problems: every agent's model has a few hundred
supported transitions, and every module's policy iteration solves systems of |S| unknowns.
Written as tensor operations over a batch, this work is bound by gathers and scatters over
millions of (entry, module) values; written as one loop per agent, compiled, it stays in the
cache. The functions here take the model's compact layout (:mod:`tactile_rl.kernels.sparse_rows`)
and the engine's arrays, grouped in tuples that travel together, and write their results in
place or into given arrays; the Python wrappers that own the shapes are
:meth:`tactile_rl.markov_model.AugmentedMarkovModel.update_episode` and
:func:`tactile_rl.agent.solve.solve_modules`.

Compiled functions are cached on disk next to this package (``cache=True``), so only the first
run on a machine pays the compilation (a few seconds).
"""
