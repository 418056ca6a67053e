"""The project's records agree with each other: CHANGELOG.md, CITATION.cff and the version."""

from __future__ import annotations

import datetime as dt
import importlib.metadata
import re
from pathlib import Path

import pytest
import yaml

import musv

ROOT = Path(__file__).resolve().parents[1]
CHANGELOG = ROOT / "CHANGELOG.md"
CITATION = ROOT / "CITATION.cff"

RELEASE = re.compile(r"## \[(\d+)\.(\d+)\.(\d+)\] - (\d{4}-\d{2}-\d{2})")
GROUPS = {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}


def version_tuple(text: str) -> tuple[int, int, int]:
    match = re.fullmatch(r"(\d+)\.(\d+)\.(\d+)", text)
    assert match, f"version {text!r} is not X.Y.Z"
    return int(match[1]), int(match[2]), int(match[3])


def headings(level: str) -> list[str]:
    return [line for line in CHANGELOG.read_text(encoding="utf-8").splitlines()
            if line.startswith(level + " ")]


def releases() -> list[tuple[tuple[int, int, int], dt.date]]:
    out = []
    for line in headings("##")[1:]:
        match = RELEASE.fullmatch(line)
        assert match, f"CHANGELOG.md: {line!r} is not '## [X.Y.Z] - YYYY-MM-DD'"
        out.append(((int(match[1]), int(match[2]), int(match[3])), dt.date.fromisoformat(match[4])))
    return out


def test_unreleased_comes_first() -> None:
    assert headings("##")[0] == "## [Unreleased]"


def test_releases_are_headed_and_in_descending_order() -> None:
    found = releases()
    assert found, "CHANGELOG.md has no release"
    versions = [v for v, _ in found]
    assert versions == sorted(versions, reverse=True), f"versions out of order: {versions}"
    assert len(set(versions)) == len(versions), f"a version is listed twice: {versions}"
    dates = [d for _, d in found]
    assert dates == sorted(dates, reverse=True), f"release dates out of order: {dates}"


def test_groups_are_keep_a_changelog_ones() -> None:
    for line in headings("###"):
        assert line[4:] in GROUPS, f"CHANGELOG.md: {line!r} is not one of {sorted(GROUPS)}"


def test_package_version_is_released_or_unreleased() -> None:
    # Either the version has its heading, or it is the next one, whose changes
    # are still under Unreleased.
    current = version_tuple(musv.__version__)
    versions = [v for v, _ in releases()]
    assert current in versions or current > versions[0], (
        f"musv {musv.__version__} has no heading in CHANGELOG.md and is older than "
        f"its latest release {'.'.join(map(str, versions[0]))}")


def test_citation_matches_the_package() -> None:
    cff = yaml.safe_load(CITATION.read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0"
    assert cff["version"] == musv.__version__
    assert cff["license"] == "MIT"
    assert cff["authors"] == [{"name": "musv developers"}]
    paper = cff["references"][0]
    assert paper["type"] == "article"
    assert paper["journal"] == "IEEE Access"
    assert paper["year"] == 2019


def test_installed_metadata_reports_the_same_version() -> None:
    try:
        installed = importlib.metadata.version("musv")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("musv is not installed")
    assert installed == musv.__version__, (
        f"installed metadata says {installed}, the source {musv.__version__}: reinstall "
        "(pip install -e .) after changing the version")
