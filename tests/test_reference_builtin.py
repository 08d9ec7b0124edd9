"""pikupiku_usd.reference.builtin: the built-in take ships in the package and reads as the sample's CSV, bit for bit."""

from __future__ import annotations

import fnmatch
import gzip
import hashlib
import tempfile
import tomllib
from pathlib import Path

import pytest

from pikupiku_usd.errors import ReferenceDataError
from pikupiku_usd.reference import LIVE_LINK_FACE, builtin, read_reference

REPO = Path(__file__).resolve().parents[1]
SAMPLE_TAKE = REPO / "sample_assets" / "reference" / "llf_alexdjulin_alex_rom_3.csv"
SAMPLE_LICENCE = REPO / "sample_assets" / "reference" / "LICENSE-alexdjulin.txt"


def test_the_packaged_file_holds_the_samples_take_byte_for_byte():
    original = SAMPLE_TAKE.read_bytes()
    assert gzip.decompress(builtin.path().read_bytes()) == original
    assert builtin.sha256() == hashlib.sha256(original).hexdigest()
    assert builtin.record() == {"name": SAMPLE_TAKE.name, "path": f"pikupiku_usd/reference/built-in/{SAMPLE_TAKE.name}.gz",
                                "sha256": hashlib.sha256(original).hexdigest()}


@pytest.mark.parametrize("fps", [30.0, 24.0, 60.0])
def test_its_curves_are_the_csvs_bit_for_bit(fps):
    packed, plain = read_reference(builtin.path(), fps=fps), read_reference(SAMPLE_TAKE, fps=fps)
    assert packed.format == plain.format == LIVE_LINK_FACE
    assert packed.source_fps == plain.source_fps and packed.frame_count == plain.frame_count
    assert [s.start for s in packed.segments] == [s.start for s in plain.segments]
    a, b = packed.curves(), plain.curves()
    assert list(a) == list(b) and len(a) == 52
    for name in b:
        assert [c.dtype for c in a[name]] == [c.dtype for c in b[name]]
        assert [c.tobytes() for c in a[name]] == [c.tobytes() for c in b[name]], name


def test_it_is_read_without_a_temporary_file(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a temporary file was made")

    for name in ("mkstemp", "mkdtemp", "NamedTemporaryFile", "TemporaryFile", "SpooledTemporaryFile", "TemporaryDirectory"):
        monkeypatch.setattr(tempfile, name, refuse)
    assert len(read_reference(builtin.path(), fps=30).segments) == 1


def test_the_package_data_ships_it_with_its_licence():
    package = REPO / "pikupiku_usd"
    shipped = [builtin.path(), builtin.path().with_name("LICENSE-alexdjulin.txt")]
    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["pikupiku_usd.reference"]
    for path in shipped:
        relative = path.relative_to(package / "reference").as_posix()
        assert any(fnmatch.fnmatch(relative, p) for p in patterns), relative
    licence = shipped[1].read_text()
    assert f"This licence covers {SAMPLE_TAKE.name}.gz in this folder" in licence
    assert "github.com/alexdjulin/LiveLinkFace-CSV-Retarget-For-Motionbuilder" in licence
    assert hashlib.sha256(SAMPLE_TAKE.read_bytes()).hexdigest() in licence
    # the MIT text itself, as the sample's copy reproduces it
    marker = "-" * 100
    assert licence.split(marker, 1)[1] == SAMPLE_LICENCE.read_text().split(marker, 1)[1]
    assert "Copyright (c) 2021 Alexandre Donciu-Julin" in licence


def test_a_package_without_it_says_so(monkeypatch, tmp_path):
    monkeypatch.setattr(builtin, "PATH", tmp_path / "gone.csv.gz")
    with pytest.raises(ReferenceDataError, match=r"gone.csv.gz: the built-in take .* is missing from the installed package; reinstall pikupiku-usd, or pass --fallback none"):
        builtin.path()
    assert builtin.sha256() is None  # the provenance of a run that never reads it records none
