"""``--forecast KEY=VALUE`` on ``uah-jax plan``/``forecast``, and warnings printed once each.

The forecast itself is replaced by a recorder that stops the command (a ``CliError``), so
these checks read what the command would pass to :func:`uah_jax.forecast` without running
one; the real forecast under these flags runs in ``test_cli.py`` and ``test_cli_plan.py``.
"""

import io
import warnings

import pytest

from uah_jax import cli
from uah_jax.cli import _common
from uah_jax.cli import plan as plan_cmd
from uah_jax.mission import default_forecast_options
from uah_jax.threats.forecast import api as forecast_api
from uah_jax.threats.forecast.config import OPTION_NAMES


def _stop(*a, **k):
    raise _common.CliError("stopped by the test")


@pytest.fixture
def forecast_calls(monkeypatch):
    """The keyword arguments of every ``uah_jax.forecast`` call (the call then stops)."""
    calls = []
    monkeypatch.setattr(forecast_api, "forecast", lambda *a, **k: (calls.append(k), _stop()))
    return calls


def test_forecast_options_parse_values_as_json_else_strings():
    got = _common.forecast_options(
        ["particles=64", "sigma=1.5", "speed_model=paper", "check=false", "pad_to=null",
         "coverage = 0.9"], {"particles": 8})
    assert got == {"particles": 64, "sigma": 1.5, "speed_model": "paper", "check": False,
                   "pad_to": None, "coverage": 0.9}
    assert type(got["particles"]) is int and type(got["sigma"]) is float
    assert _common.forecast_options(["sigma=1", "sigma=2"]) == {"sigma": 2}  # last one wins
    assert _common.forecast_options([], {"particles": 8}) == {"particles": 8}


def test_forecast_command_passes_the_options(tmp_path, forecast_calls, capsys):
    rc = cli.main(["--no-cache", "forecast", "map1", "--out", str(tmp_path), "--particles", "32",
                   "--forecast", "particles=64", "--forecast", "sigma=1.5",
                   "--forecast", "speed_model=paper"])
    assert rc == 2 and "stopped by the test" in capsys.readouterr().err
    assert forecast_calls == [dict(horizon_h=None, particles=64, sigma=1.5,
                                   speed_model="paper")]  # --forecast particles= wins


def test_forecast_command_particles_flag_still_works(tmp_path, forecast_calls):
    cli.main(["--no-cache", "forecast", "map1", "--out", str(tmp_path), "--particles", "32"])
    assert forecast_calls == [dict(horizon_h=None, particles=32)]


def test_plan_command_passes_the_options_to_fly(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(plan_cmd, "fly", lambda *a, **k: (calls.append(k), _stop()))
    rc = cli.main(["--no-cache", "plan", "map1", "--out", str(tmp_path), "--particles", "32",
                   "--forecast", "sigma=1.5", "--forecast", "speed_model=paper"])
    assert rc == 2 and "stopped by the test" in capsys.readouterr().err
    want = {**default_forecast_options(), "particles": 32, "sigma": 1.5,
            "speed_model": "paper"}
    assert len(calls) == 1 and calls[0]["forecast_options"] == want


@pytest.mark.parametrize("command", ["forecast", "plan"])
def test_unknown_key_is_refused_with_the_accepted_names(tmp_path, command, capsys,
                                                        forecast_calls):
    rc = cli.main(["--no-cache", command, "map1", "--out", str(tmp_path),
                   "--forecast", "sigmaa=1.5"])
    err = capsys.readouterr().err
    assert rc == 2 and not forecast_calls
    assert err.count("\n") == 1 and err.startswith("uah-jax: error: --forecast: ")
    assert "unknown forecast option(s) ['sigmaa']" in err
    for name in OPTION_NAMES:  # split_options' own list, whatever it holds
        assert repr(name) in err


@pytest.mark.parametrize("pair, match", [
    ("sigma=abc", "`sigma` (='abc')"),
    ("particles=0", "`particles`"),
    ("speed_model=fast", "`speed_model` (='fast')"),
    ("particles", "--forecast 'particles': use KEY=VALUE"),
    ("=3", "use KEY=VALUE"),
])
def test_bad_value_is_one_line_naming_it(tmp_path, pair, match, capsys, forecast_calls):
    rc = cli.main(["--no-cache", "forecast", "map1", "--out", str(tmp_path), "--forecast", pair])
    err = capsys.readouterr().err
    assert rc == 2 and not forecast_calls
    assert err.count("\n") == 1 and match in err, err


def test_a_warning_storm_is_printed_once_with_its_count(tmp_path, monkeypatch, capsys):
    def noisy(*a, **k):
        for _ in range(40):
            warnings.warn("a particle cloud overflowed its crop", UserWarning, stacklevel=1)
        warnings.warn("only once", UserWarning, stacklevel=1)
        warnings.warn("two\nlines", RuntimeWarning, stacklevel=1)
        _stop()  # the command fails: the warnings are still printed

    monkeypatch.setattr(forecast_api, "forecast", noisy)
    rc = cli.main(["--no-cache", "forecast", "map1", "--out", str(tmp_path),
                   "--forecast", "particles=16"])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2
    assert err == ["warning: a particle cloud overflowed its crop (40 times)",
                   "warning: only once",
                   "warning: RuntimeWarning: two lines",
                   "uah-jax: error: stopped by the test"]


def test_collect_warnings_prints_on_interrupt_and_restores_the_filters():
    before, show = list(warnings.filters), warnings.showwarning
    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with _common.collect_warnings(out) as counts:
            for _ in range(3):
                warnings.warn("crop overflow", UserWarning, stacklevel=1)
            raise KeyboardInterrupt
    assert counts == {("UserWarning", "crop overflow"): 3}
    assert out.getvalue() == "warning: crop overflow (3 times)\n"
    assert warnings.filters == before and warnings.showwarning is show
    out = io.StringIO()
    with _common.collect_warnings(out):
        pass
    assert out.getvalue() == ""  # nothing raised, nothing printed
