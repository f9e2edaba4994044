"""The one-line error of a refused command, as every CLI test checks it (shared by the test modules)."""

from quietpaw.cli import main


def one_line_error(capsys, argv, *fragments) -> str:
    """Run the CLI in this process: exit 2, one line on stderr beginning `quietpaw CMD: error:`, holding
    every fragment, and no traceback (argparse's own errors exit through SystemExit)."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"quietpaw {argv[0]}: error: ") and err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, err
    return err
