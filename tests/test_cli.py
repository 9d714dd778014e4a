"""The command line: `uah-jax show` prints the straight line's cost and writes a PNG."""

import os

import pytest

from uah_jax import cli


def test_show_map1_prints_breakdown_and_writes_png(tmp_path, capsys):
    assert cli.main(["show", "map1", "--out", str(tmp_path), "--n", "8"]) == 0
    out = capsys.readouterr().out
    for name in ("f1 length", "f2 threat", "f3 altitude", "g1 yaw", "g2 pitch", "g3 collision",
                 "total J"):
        assert name in out
    png = tmp_path / "map1_show.png"
    assert png.exists() and png.stat().st_size > 20_000
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_show_from_json_and_bad_names(tmp_path):
    import uah_jax

    path = tmp_path / "m2.json"
    uah_jax.scenarios.map2().to_json(path)
    assert cli.main(["show", str(path), "--out", str(tmp_path), "--n", "4"]) == 0
    assert os.path.exists(tmp_path / "map2_show.png")
    with pytest.raises(SystemExit, match="unknown scenario 'map9'"):
        cli.main(["show", "map9"])
    with pytest.raises(SystemExit, match="scenario file not found"):
        cli.main(["show", str(tmp_path / "nope.json")])
    with pytest.raises(SystemExit, match=r"--n \(=0\) must be >= 1"):
        cli.main(["show", "map1", "--n", "0"])
