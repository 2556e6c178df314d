"""LSPI timings (issue 2): medians of several runs.

(a) ``lspi_from_samples`` on 50,000 transitions of a random sparse MDP (36 states, 15 actions,
    3 successors per pair);
(b) the model solve at the finger's size (36 states, 8 primitives + 7 module actions,
    8 modules together): ``model_terms`` + ``policy_iteration``, from a cold start and warm-
    started from the previous policy as the agent does between episodes;
(c) the same as (b) with 400 states;
(d) the solver the agent runs between episodes (:func:`tactile_rl.agent.solve.solve_modules`,
    compiled, every module's problem from :mod:`tactile_rl.agent.problems`) on a finger-sized
    agent's model (36 states, 8 primitives, 5 inSkills: 7 modules), cold and warm-started; and
    for 500 such agents in one call, per agent. (a)-(c) time the generic torch LSPI of the
    library API; (d) is what the curious agent spends.

Run: ``python benchmarks/lspi.py [--json PATH | --no-json]`` (prints milliseconds; the
figures also go to ``benchmarks/results/lspi.json``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
from record import BenchmarkRecord, add_json_options

from tactile_rl.agent import AgentConfig, ModuleLayout
from tactile_rl.agent.solve import solve_modules
from tactile_rl.lspi import lspi_from_samples, solve_model
from tactile_rl.markov_model import AugmentedMarkovModel


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def random_sparse_model(S: int, A: int, M: int, successors: int, generator: torch.Generator):
    p = torch.zeros(S, A, S, dtype=torch.float64)
    nxt = torch.rand(S, A, S, generator=generator).argsort(-1)[..., :successors]
    p.scatter_(-1, nxt, torch.rand(S, A, successors, generator=generator, dtype=torch.float64))
    p /= p.sum(-1, keepdim=True)
    support = p > 0
    d = torch.where(support, torch.randint(1, 6, (S, A, S), generator=generator), 0).double()
    r = torch.rand(M, S, A, S, generator=generator, dtype=torch.float64) * support
    z = torch.rand(M, S, A, S, generator=generator, dtype=torch.float64) * support * 0.5
    return p, d, r, z


def bench_samples(repeats: int) -> float:
    gen = torch.Generator().manual_seed(0)
    S, A, N = 36, 15, 50_000
    successors = torch.rand(S, A, S, generator=gen).argsort(-1)[..., :3]  # [S, A, 3]
    s = torch.randint(S, (N,), generator=gen)
    a = torch.randint(A, (N,), generator=gen)
    s2 = successors[s, a, torch.randint(3, (N,), generator=gen)]
    r = torch.rand(N, generator=gen, dtype=torch.float64)
    return median_ms(lambda: lspi_from_samples(s, a, r, s2, n_states=S, n_actions=A,
                                               gamma=0.95), repeats)


def bench_model(S: int, repeats: int) -> tuple[float, float, int]:
    gen = torch.Generator().manual_seed(1)
    P, A, M = 8, 15, 8
    p, d, r, z = random_sparse_model(S, A, M, 3, gen)
    allowed = torch.ones(M, S, A, dtype=torch.bool)
    allowed[0, :, P:] = False  # one module with primitives only, as a real action set
    rate = torch.zeros(M, dtype=torch.bool)
    rate[-1] = True
    optimistic = torch.zeros(M, dtype=torch.bool)
    optimistic[1] = True
    primitive = torch.arange(A) < P

    def solve(start: torch.Tensor | None = None):
        return solve_model(p, d, r, z, allowed, gamma=0.95, rate=rate, optimistic=optimistic,
                           primitive=primitive, start_policy=start)

    result = solve()
    cold = median_ms(solve, repeats)
    warm = median_ms(lambda: solve(result.policy), repeats)
    return cold, warm, int(result.iterations.max())


def bench_agent_solver(agents: int, repeats: int) -> tuple[float, float]:
    """Milliseconds of the agent's module solve (cold, warm) for ``agents`` finger models."""
    config = AgentConfig.finger()
    layout = ModuleLayout(8, config.k)
    S, A, T = 36, layout.n_actions, layout.n_tracked
    gen = torch.Generator().manual_seed(2)
    model = AugmentedMarkovModel(S, A, T, config.model, batch_shape=(agents,))
    dense = {name: model.dense(name) for name in ("p", "d", "counts", "r", "z")}
    for b in range(agents):
        p, d, r, z = random_sparse_model(S, A, T, 3, gen)
        dense["p"][b], dense["d"][b], dense["r"][b], dense["z"][b] = p, d, r, z
        dense["counts"][b] = (p > 0).double() * torch.randint(1, 5, (S, A, S), generator=gen)
    model.load_dense(**dense)
    progress = torch.rand(agents, config.k, generator=gen, dtype=torch.float64) * 0.2
    result = solve_modules(model, layout, config, progress)
    cold = median_ms(lambda: solve_modules(model, layout, config, progress), repeats)
    warm = median_ms(lambda: solve_modules(model, layout, config, progress,
                                           start_policy=result.policy), repeats)
    return cold, warm


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    add_json_options(parser)
    record = BenchmarkRecord("lspi", parser.parse_args())
    # Do not call torch.set_num_threads(2) here: with torch 2.13.0's CPU wheel, a batched
    # float64 solve of 400 x 400 systems after that call aborts with "Intel oneMKL ERROR:
    # Parameter 6 was incorrect on entry to DLASWP" and hangs (seen on this 2-core machine).
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads (torch's default)")
    samples = bench_samples(repeats=15)
    print(f"(a) lspi_from_samples, 50,000 transitions, 36 x 15:   "
          f"{samples:8.2f} ms (target <= 50)")
    record.add("(a) lspi_from_samples, 50,000 transitions, 36 x 15", samples, "ms", ("<=", 50))
    cold, warm, iters = bench_model(36, repeats=50)
    print(f"(b) model solve, 36 states, 15 actions, 8 modules:     {cold:8.2f} ms cold "
          f"({iters} policy iterations), {warm:.2f} ms warm-started (target <= 2)")
    record.add("(b) model solve, 36 states, 8 modules, cold", cold, "ms")
    record.add("(b) policy iterations of the cold solve", iters, "iterations")
    record.add("(b) model solve, 36 states, 8 modules, warm-started", warm, "ms", ("<=", 2))
    cold, warm, iters = bench_model(400, repeats=7)
    print(f"(c) model solve, 400 states, 15 actions, 8 modules:    {cold:8.2f} ms cold "
          f"({iters} policy iterations), {warm:.2f} ms warm-started (target <= 100)")
    record.add("(c) model solve, 400 states, 8 modules, cold", cold, "ms", ("<=", 100))
    record.add("(c) policy iterations of the cold solve", iters, "iterations")
    record.add("(c) model solve, 400 states, 8 modules, warm-started", warm, "ms")
    cold, warm = bench_agent_solver(1, repeats=50)
    print(f"(d) the agent's module solver, one finger agent (7 modules): {cold:6.3f} ms cold, "
          f"{warm:.3f} ms warm-started")
    record.add("(d) the agent's module solver, one finger agent, cold", cold, "ms")
    record.add("(d) the agent's module solver, one finger agent, warm-started", warm, "ms")
    cold, warm = bench_agent_solver(500, repeats=5)
    print(f"    500 finger agents in one call: {cold / 500:.3f} ms cold, {warm / 500:.3f} ms "
          f"warm-started per agent")
    record.add("(d) 500 finger agents in one call, cold, per agent", cold / 500, "ms")
    record.add("(d) 500 finger agents in one call, warm-started, per agent", warm / 500, "ms")
    record.write()


if __name__ == "__main__":
    main()
