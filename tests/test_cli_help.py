"""`--help` lists the choices: every option with a fixed set of values names them,
and `v2w distill --help` names every teacher spec the code accepts."""

from __future__ import annotations

import argparse

import pytest

from v2w_cli.main import _all_parsers, build_parser


def _help(parser) -> str:
    return " ".join(parser.format_help().split())


def test_every_option_with_fixed_values_lists_them():
    checked = 0
    for parser in _all_parsers(build_parser()):
        text = _help(parser)
        for action in parser._actions:
            listed = action.help != argparse.SUPPRESS
            if action.choices and not isinstance(action, argparse._SubParsersAction) and listed:
                for choice in action.choices:
                    assert str(choice) in text, (parser.prog, action.dest, choice)
                checked += 1
    assert checked >= 8, checked


def test_distill_help_names_every_teacher_spec():
    pytest.importorskip("torch")
    from v2w_policies.training import sim_teachers
    from v2w_policies.training.teachers import available_teachers

    distill = next(p for p in _all_parsers(build_parser()) if p.prog.endswith(" distill"))
    text = _help(distill)
    for name in available_teachers():
        if name != "learned":  # the learned teacher is given as its checkpoint folder
            assert f"'{name}" in text, name
    assert "teacher checkpoint folder" in text
    for kind in sim_teachers.DEGRADATIONS:
        assert kind in text.split("degraded:")[1].split("'")[0], kind
    assert "oracle-idm:<" + "|".join(sim_teachers.TRUE_ACTION_DEGRADATIONS) + ">" in text


def test_eval_help_names_every_registered_policy():
    from v2w_policies import registry

    text = _help(next(p for p in _all_parsers(build_parser()) if p.prog.endswith(" eval")))
    for name in registry.available():
        assert name in text, name


def test_every_db_option_is_the_shared_one():
    """``--db`` of every command: one default, and its help says whether the command writes the database."""
    dbs = {}
    for parser in _all_parsers(build_parser()):
        for action in parser._actions:
            if "--db" in action.option_strings:
                dbs[parser.prog] = action
    assert set(dbs) == {"v2w eval", "v2w results list", "v2w leaderboard"}
    assert {a.default for a in dbs.values()} == {"results.db"}
    assert "record every episode" in dbs["v2w eval"].help
    for prog in ("v2w results list", "v2w leaderboard"):
        assert "read-only" in dbs[prog].help, prog
