"""Threat files (TOML, CSV, GeoJSON) and passphrase keys (``lavlink keygen --passphrase``), no sockets."""

from __future__ import annotations

import io
import json
import stat
from pathlib import Path

import pytest

from lavlink.cli import main
from lavlink.operator.files import load_threats
from lavlink.operator.keys import PassphraseError, passphrase_key
from lavlink.operator.protocol import ADD
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.signing import load_key


def test_toml_csv_and_geojson_give_the_same_threats(tmp_path: Path) -> None:
    toml = tmp_path / "t.toml"
    toml.write_text("[[threats]]\nid = 1\nlat = 47.4\nlon = 8.6\nradius_m = 1500\n\n"
                    "[[threats]]\nid = 2\nlat = -35.3\nlon = 149.1\nradius_m = 800\ndegree = 2\n"
                    "vel = [1.5, -2.0]\nttl_s = 600\n")
    csv = tmp_path / "t.csv"
    csv.write_text("# threats for today\nid,lat,lon,radius_m,degree,vel_north,vel_east,ttl_s\n"
                   "1,47.4,8.6,1500,,,,\n\n2,-35.3,149.1,800,2,1.5,-2.0,600\n")
    geojson = tmp_path / "t.geojson"
    geojson.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.6, 47.4]},
         "properties": {"id": 1, "radius": 1500}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [149.1, -35.3]},
         "properties": {"id": 2, "radius_m": 800, "degree": 2, "vel_north": 1.5, "vel_east": -2.0, "ttl_s": 600}}]}))
    a, b, c = (load_threats(p) for p in (toml, csv, geojson))
    assert a == b == c
    assert a[1].action == ADD and (a[1].lat_deg, a[1].degree, a[1].vel_east_mps, a[1].ttl_s) == (-35.3, 2.0, -2.0, 600.0)


@pytest.mark.parametrize("name, text, field", [
    ("a.toml", "[[threats]]\nid = 1\nlat = 47\nlon = 8\nradius_m = -1\n", "threats[0].radius_m"),
    ("a.toml", "[[threats]]\nid = 1\nlat = 47\nlon = 8\n", "threats[0].radius_m"),
    ("a.toml", "[[threats]]\nid = 1\nlat = 47\nlon = 8\nradius_m = 5\ncolour = 1\n", "threats[0].colour"),
    ("a.toml", "[[threats]]\nid = -1\nlat = 47\nlon = 8\nradius_m = 5\n", "threats[0].id"),
    ("a.csv", "id,lat,lon\n1,2,3\n", "header"),
    ("a.csv", "id,lat,lon,radius_m\n1,47,8,abc\n", "row 1.radius_m"),
    ("a.csv", "id,lat,lon,radius_m\n1,47,8,5\n1,47,8,5\n", "id"),
    ("a.geojson", '{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": '
                  '{"type": "Polygon", "coordinates": []}, "properties": {}}]}', "features[0].geometry.coordinates"),   # a polygon is a zone: its ring is wrong
    ("a.geojson", "{not json", "line 1"),
    ("a.kml", "<kml/>", "file"),
])
def test_bad_threat_files_name_the_file_the_entry_and_the_field(tmp_path: Path, name: str, text: str,
                                                               field: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_threats(path)
    assert str(exc.value).startswith(f"{path}: {field}: expected")


def test_keygen_passphrase_writes_the_key_mavproxys_signing_module_derives(tmp_path: Path, capsys, monkeypatch) -> None:
    mavproxy_signing = pytest.importorskip("MAVProxy.modules.mavproxy_signing")
    word = "correct-horse-battery-staple"
    # MAVProxy 1.8.75: SigningModule.passphrase_to_key (it does not use its instance)
    mavproxy_key = mavproxy_signing.SigningModule.passphrase_to_key(None, word)
    out = tmp_path / "bridge.key"
    assert main(["keygen", str(out), "--passphrase", word]) == 0
    assert load_key(out) == mavproxy_key == passphrase_key(word)
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert main(["keygen", str(out), "--passphrase", word]) == 1            # never overwritten by accident
    # from stdin, and a short passphrase is accepted with a warning
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["keygen", str(out), "--passphrase", "--force"]) == 0
    assert load_key(out) == mavproxy_signing.SigningModule.passphrase_to_key(None, "short")
    assert "can be guessed offline" in capsys.readouterr().err
    for bad in ("two words", "", "naïve"):
        with pytest.raises(PassphraseError):
            passphrase_key(bad)
    assert main(["keygen", str(tmp_path / "x.key"), "--passphrase", "two words"]) == 2
    assert not (tmp_path / "x.key").exists()
