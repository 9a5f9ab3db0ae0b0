"""Shared check for the CLI's bad-input contract: exit 2, one line, no traceback, no output."""

from __future__ import annotations

import pytest

from imrac.cli import main


def usage_error(capsys: pytest.CaptureFixture[str], argv: list[str], *words: str) -> str:
    """Run ``imrac argv``; assert the contract and that the line names ``words``; return it."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (argv, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), err
    assert lines[0].startswith("imrac: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert out == ""
    return lines[0]
