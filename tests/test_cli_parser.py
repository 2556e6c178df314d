"""The command line's errors: one line on stderr that names the subcommand (its whole usage
is for --help), exit status 2; and the parser's record of its options."""

import re

import pytest

from tactile_rl.trainers import cli
from tactile_rl.trainers.cli_parser import CommandParser


@pytest.mark.parametrize("only_named", [False, True], ids=["every-command", "named-command"])
@pytest.mark.parametrize(("argv", "said"), [
    (["explore", "--episods", "3"],
     "tactile-rl explore: error: unrecognized arguments: --episods 3 "
     "(see tactile-rl explore --help)"),
    (["explore", "--seed", "abc"],
     "tactile-rl explore: error: argument --seed: invalid int value: 'abc' "
     "(see tactile-rl explore --help)"),
    (["reproduce", "fig5", "--bogus"],
     "tactile-rl reproduce fig5: error: unrecognized arguments: --bogus "
     "(see tactile-rl reproduce fig5 --help)"),
    ([], "tactile-rl: error: the following arguments are required: COMMAND "
         "(see tactile-rl --help)"),
])
def test_an_argument_error_is_one_line_naming_the_command(argv, said, only_named, capsys):
    parser = cli.build_parser(argv[:1] if only_named else None)
    with pytest.raises(SystemExit) as done:
        parser.parse_args(argv)
    assert done.value.code == 2
    assert capsys.readouterr().err == said + "\n"


def test_the_parser_records_every_option_its_groups_add():
    parser = CommandParser(prog="t")
    parser.add_argument("--seed", type=int, default=0)
    group = parser.add_argument_group("model")
    group.add_argument("--w-p", type=float)
    which = group.add_mutually_exclusive_group()
    which.add_argument("--a", action="store_true")
    which.add_argument("--b", action="store_true")
    assert [a.option_strings[-1] for a in parser.options] == ["--help", "--seed", "--w-p", "--a",
                                                                "--b"]
    assert parser.option("w_p") is parser.options[2] and parser.option("--w-p") is not None
    assert parser.option("nothing") is None
    with pytest.raises(SystemExit):  # the exclusive group still excludes
        parser.parse_args(["--a", "--b"])


def test_every_option_of_every_command_is_recorded():
    """The record is what the sweep checks a grid key against and what the resume command
    repeats: it holds every option argparse knows (its help lists them all)."""
    parser = cli.build_parser()
    for name, command in parser.subcommands.items():
        parsers = command.subcommands.values() if name == "reproduce" else [command]
        for leaf in parsers:
            helped = leaf.format_help()
            flags = [a.option_strings[-1] for a in leaf.options if a.option_strings]
            assert flags and all(flag in helped for flag in flags)
            usage = helped.split("\n\n")[0]  # argparse's usage lists every option
            shown = set(re.findall(r"--[a-z0-9][a-z0-9-]*", usage))
            assert shown == {a.option_strings[-1] for a in leaf.options} - {"--help"}, name
