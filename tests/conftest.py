"""Shared test set-up: Taichi runs once per session, on the CPU, in float64, started as the
command line starts it (tdem.backend.init_taichi, which also limits numpy's and scipy's BLAS to
one thread)."""
import logging
import sys

import pytest

from tdem.backend import init_taichi


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu_f64():
    """Initialise Taichi once: CPU backend, float64 default, errors only in the log."""
    init_taichi("cpu")
    yield


@pytest.fixture(autouse=True)
def own_test_cache(monkeypatch, tmp_path_factory):
    """Each test its own empty cache of calibrate's virtual tests (tdem.testcache), also for the
    processes it starts: no test reads another's results, none writes into the user's."""
    monkeypatch.setenv("TDEM_CACHE_DIR", str(tmp_path_factory.mktemp("tdem-cache")))


@pytest.fixture
def tdem_cli(monkeypatch, capfd):
    """``tdem ARGV`` in this process: ``run(argv, cwd=None) -> (exit status, stdout, stderr)``.

    tdem.cli.main as the executable calls it (``sys.exit(main())``; argparse's exits give their
    status), in ``cwd`` if given, with CI set as the executable tests set it. Taichi is this
    session's (CPU, float64: what ``--arch cpu`` starts), so cli.init_taichi only checks the
    arch. The library's log records of WARNING and above go to stderr in the command line's
    format, as the executable's logging.basicConfig sends them."""
    from tdem import cli

    def same_taichi(arch: str) -> None:
        assert arch == "cpu", arch

    monkeypatch.setattr(cli, "init_taichi", same_taichi)
    monkeypatch.setenv("CI", "1")
    for name in ("TDEM_DEBUG", "TDEM_LOG"):
        monkeypatch.delenv(name, raising=False)

    def run(argv, cwd=None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        monkeypatch.setattr(sys, "argv", ["tdem", *map(str, argv)])   # what tdem writes of its command
        capfd.readouterr()
        handler = logging.StreamHandler(sys.stderr)
        handler.setLevel(logging.WARNING)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logging.getLogger().addHandler(handler)
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
        finally:
            logging.getLogger().removeHandler(handler)
        out, err = capfd.readouterr()
        return rc, out, err
    return run
