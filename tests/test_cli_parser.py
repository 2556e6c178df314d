"""The command line's errors: one line on stderr that names the subcommand (its whole usage
is for --help), exit status 2, for the parser and for the cached option table alike."""

import pytest
from tactile_rl.trainers import cli, cli_cache


@pytest.mark.parametrize("cached", [False, True], ids=["parser", "cached-table"])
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
def test_an_argument_error_is_one_line_naming_the_command(argv, said, cached, capsys):
    parser = cli.build_parser(argv)
    if cached:
        parser = cli_cache.rebuild(cli_cache.describe(parser))
    with pytest.raises(SystemExit) as done:
        parser.parse_args(argv)
    assert done.value.code == 2
    assert capsys.readouterr().err == said + "\n"
