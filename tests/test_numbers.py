"""Stable numbers in written documents: one rounding, one version stamp (metrology.foundation.numbers,
metrology.foundation.files)."""

import importlib.metadata
import json
import sys

import numpy as np
import pytest

from metrology.foundation.files import package_version
from metrology.foundation.numbers import rounded, rounded_list, rounded_optional, significant


def test_rounding_is_fixed_and_never_writes_minus_zero():
    assert rounded(1.23456789, 6) == 1.234568
    assert json.dumps([rounded(-1e-9, 6), rounded(-2.5e-7, 6)]) == "[0.0, 0.0]"
    assert rounded_list(np.array([[1.0000004, -3e-8], [2.5, -7.1234567]]), 6) == [1.0, 0.0, 2.5, -7.123457]
    assert rounded_optional(None, 6) is None and rounded_optional(0.1234564, 6) == 0.123456
    assert isinstance(rounded(np.float32(0.5), 3), float) and type(rounded(np.float64(2.0), 3)) is float


def test_significant_digits_keep_tiny_probabilities_visible():
    assert significant(1.234567891234e-12, 9) == 1.23456789e-12
    assert significant(0.999999999987, 9) == 1.0
    assert json.dumps(significant(-0.0, 9)) == "0.0"


def test_version_is_the_installed_packages_or_a_marked_unknown(monkeypatch):
    try:
        installed = importlib.metadata.version("oring")
    except importlib.metadata.PackageNotFoundError:
        installed = "0.0.0+unknown"
    assert package_version() == installed

    monkeypatch.setattr(sys, "path", [])  # a source tree never installed: nothing on the path
    assert package_version() == "0.0.0+unknown"


def _installed(folder, info: str, file: str, version: str) -> None:
    (folder / info).mkdir()
    (folder / info / file).write_text(f"Metadata-Version: 2.1\nName: oring\nVersion: {version}\n\nText\n")


@pytest.mark.parametrize(
    ("info", "file"),
    [
        ("oring-9.8.7.dist-info", "METADATA"),
        ("Oring-9.8.7.dist-info", "METADATA"),
        ("oring.egg-info", "PKG-INFO"),
    ],
)
def test_version_is_found_where_importlib_metadata_finds_it(tmp_path, monkeypatch, info, file):
    # A wheel's (or an editable install's) dist-info ahead of the real one on the path, or the egg-info
    # folder a setuptools build leaves in a source tree: the first on the path wins, as
    # importlib.metadata has it.
    _installed(tmp_path, info, file, "9.8.7")
    monkeypatch.setattr(sys, "path", [str(tmp_path / "absent"), str(tmp_path), *sys.path])
    assert package_version() == importlib.metadata.version("oring") == "9.8.7"


def test_version_beside_a_zip_on_the_path_is_importlib_metadatas(tmp_path, monkeypatch):
    # A zip on the path (read by importlib.metadata alone) ahead of an installed dist-info.
    import zipfile

    with zipfile.ZipFile(tmp_path / "bundle.zip", "w") as bundle:
        metadata = "Metadata-Version: 2.1\nName: oring\nVersion: 1.2.3\n"
        bundle.writestr("oring-1.2.3.dist-info/METADATA", metadata)
    _installed(tmp_path, "oring-9.8.7.dist-info", "METADATA", "9.8.7")
    monkeypatch.setattr(sys, "path", [str(tmp_path / "bundle.zip"), str(tmp_path), *sys.path])
    assert package_version() == importlib.metadata.version("oring") == "1.2.3"


def test_an_egg_info_file_is_left_to_importlib_metadata(tmp_path, monkeypatch):
    # An old-style egg-info *file* (not a folder) ahead of an installed dist-info: importlib.metadata's.
    (tmp_path / "oring.egg-info").write_text("Metadata-Version: 1.0\nName: oring\nVersion: 4.5.6\n")
    (tmp_path / "site").mkdir()
    _installed(tmp_path / "site", "oring-9.8.7.dist-info", "METADATA", "9.8.7")
    monkeypatch.setattr(sys, "path", [str(tmp_path), str(tmp_path / "site"), *sys.path])
    assert package_version() == importlib.metadata.version("oring")


def test_a_version_after_a_line_that_is_no_header_is_importlib_metadatas(tmp_path, monkeypatch):
    # The email parser ends the headers at a line that is neither a header nor a continuation.
    (tmp_path / "oring-5.0.dist-info").mkdir()
    (tmp_path / "oring-5.0.dist-info" / "METADATA").write_text("Name: oring\nbogus\nVersion: 5.0\n")
    monkeypatch.setattr(sys, "path", [str(tmp_path), *sys.path])
    assert package_version() == (importlib.metadata.version("oring") or "0.0.0+unknown")


def test_a_layout_left_to_importlib_metadata_without_the_package_is_unknown(monkeypatch):
    import metrology.foundation.installed as installed

    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(installed, "_plain_dist_info_version", lambda name: None)
    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert package_version() == "0.0.0+unknown"
