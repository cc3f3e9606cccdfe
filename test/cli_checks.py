"""Checks of the command line's refusals shared by the tests that call ride_sim.cli.main in-process."""

from __future__ import annotations

from ride_sim.cli import main


def refused(capsys, argv, *words, code=2):
    """main(argv) exits ``code`` with one line ``ride-sim: error: ...`` holding every word."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("ride-sim: warning")]
    assert rc == code, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("ride-sim: error: ") and "Traceback" not in err, err
    for word in words:
        assert str(word) in lines[0], (word, lines[0])
    return lines[0]
