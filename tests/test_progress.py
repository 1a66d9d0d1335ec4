"""tensionctl.progress: on only when enabled and on a terminal (or forced), always on stderr."""

from __future__ import annotations

import io

import pytest

from tensionctl import progress as pg


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def tty(monkeypatch):
    """Progress's standard error replaced by a terminal that records what is written, and what
    reaches the real standard output (pytest's capture)."""
    err = _Tty()
    monkeypatch.delenv(pg.ENV, raising=False)
    monkeypatch.setattr(pg, "_stderr", lambda: err)
    return err


def test_off_by_default_and_by_scope(tty, capsys):
    err = tty
    assert list(pg.progress(range(3), desc="x")) == [0, 1, 2]
    pg.note("hello")
    assert err.getvalue() == "" and capsys.readouterr().out == ""
    assert not pg.active()
    with pg.scope(True):
        assert pg.active()
        assert not pg.active(False)  # explicit wins over the ambient setting
        with pg.scope(False):
            assert not pg.active()
        assert pg.active()
    assert not pg.active()


def test_bar_and_note_print_to_stderr_only(tty, capsys):
    err = tty
    assert list(pg.progress([1, 2, 3], desc="stage-a", enabled=True)) == [1, 2, 3]
    with pg.bar(total=4, desc="stage-b", enabled=True, unit="run") as b:
        assert b.shown
        b.advance()
        b.update_to(4)
        b.postfix("best 1.0")
    pg.note("a note", enabled=True)
    text = err.getvalue()
    assert "stage-a" in text and "stage-b" in text and "a note\n" in text
    assert capsys.readouterr().out == ""


def test_not_a_terminal_is_quiet_unless_forced(monkeypatch):
    err = io.StringIO()  # isatty() is False
    monkeypatch.setattr(pg, "_stderr", lambda: err)
    monkeypatch.delenv(pg.ENV, raising=False)
    pg.note("one", enabled=True)
    with pg.bar(total=2, enabled=True) as b:
        assert not b.shown
        b.advance(2)  # a silent bar accepts every call
        b.describe("x")
    assert err.getvalue() == ""
    monkeypatch.setenv(pg.ENV, "always")
    pg.note("two", enabled=True)
    pg.note("three", enabled=False)  # forcing does not override an explicit off (--quiet)
    assert err.getvalue() == "two\n"
    monkeypatch.setenv(pg.ENV, "never")
    monkeypatch.setattr(pg, "_stderr", _Tty)
    assert not pg.active(True)


def test_compile_notice_once_and_only_uncached(tty, monkeypatch):
    err = tty
    cached = {"yes": True}
    monkeypatch.setattr(pg, "_NOTIFIED", set())  # the process's own record is restored afterwards
    monkeypatch.setattr(pg, "_cached", lambda kernel: cached["yes"])

    def run_fake(): ...

    assert not pg.compile_notice(run_fake, enabled=True)  # cached: nothing to say
    cached["yes"] = False
    assert not pg.compile_notice(run_fake)  # ambient off
    with pg.scope(True):
        assert pg.compile_notice(run_fake)
        assert not pg.compile_notice(run_fake)  # once per process
    assert err.getvalue() == "compiling the closed-loop simulator (first run only, about 25 s)...\n"


def test_cache_probe_sees_numbas_own_index(monkeypatch, tmp_path):
    """The probe's file pattern is the one numba writes: a small kernel compiled through
    tensionctl's njit into an empty cache folder is not cached before its first call, is after."""
    pytest.importorskip("numba")
    from tensionctl import _jit

    monkeypatch.setattr(_jit, "cache_dir", lambda: tmp_path)

    def probe_kernel(x):
        return x + 1.0

    k = _jit.njit(probe_kernel)
    assert not pg._cached(k)
    assert k(1.0) == 2.0
    assert pg._cached(k)
