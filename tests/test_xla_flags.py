"""dnpr.xla_flags: the CPU fusion-emitter option is added to XLA_FLAGS once, never over the
user's own setting, and this process runs with it (the suite imports dnpr first)."""

import os

from dnpr import xla_flags


def test_the_option_is_added_once_and_the_users_choice_stands(monkeypatch):
    monkeypatch.setattr(xla_flags, "_backend_started", lambda: False)
    monkeypatch.setattr(xla_flags, "_jaxlib_knows_option", lambda: True)
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert xla_flags.apply(env)
    assert env["XLA_FLAGS"] == f"--xla_force_host_platform_device_count=2 {xla_flags.FLAG}"
    assert xla_flags.apply(env) and env["XLA_FLAGS"].count(xla_flags.OPTION) == 1
    mine = {"XLA_FLAGS": f"--{xla_flags.OPTION}=true"}
    assert not xla_flags.apply(mine) and mine["XLA_FLAGS"] == f"--{xla_flags.OPTION}=true"
    empty = {}
    assert xla_flags.apply(empty) and empty["XLA_FLAGS"] == xla_flags.FLAG


def test_nothing_is_added_where_it_could_not_act_or_xla_would_not_know_it(monkeypatch):
    monkeypatch.setattr(xla_flags, "_jaxlib_knows_option", lambda: True)
    monkeypatch.setattr(xla_flags, "_backend_started", lambda: True)
    env = {}
    assert not xla_flags.apply(env) and "XLA_FLAGS" not in env
    monkeypatch.setattr(xla_flags, "_backend_started", lambda: False)
    monkeypatch.setattr(xla_flags, "_jaxlib_knows_option", lambda: False)
    assert not xla_flags.apply(env) and "XLA_FLAGS" not in env


def test_this_process_runs_with_the_legacy_emitters():
    assert xla_flags._jaxlib_knows_option()  # the jaxlib the project installs
    assert xla_flags.LEGACY_CPU_EMITTERS and xla_flags.FLAG in os.environ["XLA_FLAGS"].split()
