"""``--help`` shows the docstrings as text: no reST markup (double backticks, roles)."""

from __future__ import annotations

import re

import pytest

from vamos_sim import cli
from vamos_sim._cli_help import plain

_MARKUP = re.compile(r"``|:(class|func|meth|mod|attr|data):`")


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_help_has_no_rest_markup(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([*name.split(), "--help"]) == 0
    printed = capsys.readouterr()
    text = printed.out + printed.err
    assert "usage" in text.lower()
    bad = [ln for ln in text.splitlines() if _MARKUP.search(ln)]
    assert not bad, bad


def test_plain_drops_literals_and_roles() -> None:
    assert plain("give ``--out DIR`` (``s3://b/x``)") == "give --out DIR (s3://b/x)"
    assert plain("a ``vamos-sim robots\nlist`` b") == "a vamos-sim robots\nlist b"
    assert plain(":class:`~vamos_sim.robots.RobotSpec` or :func:`vamos_sim.affordance.load`") == (
        "RobotSpec or vamos_sim.affordance.load"
    )
    assert plain("no markup: `one` backtick, 2 * 3") == "no markup: `one` backtick, 2 * 3"
