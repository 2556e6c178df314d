"""The command line's options, one module per subcommand whose own module imports torch.

Each module here has the subcommand's ``add_arguments(parser)`` and imports only light modules
(the standard library, the frozen config dataclasses, the run folder's rules), so that
``tactile-rl COMMAND --help`` and argument errors answer at once; the subcommand's ``run(args)``
and everything it needs are imported only once the command line has parsed
(:mod:`tactile_rl.trainers.cli`).
"""
