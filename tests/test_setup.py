"""The set-up installs exactly the lock: uv.lock, scripts/setup.sh, scripts/lock.sh, README."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PROJECT = "raptor-tracker"
SETUP_EXTRAS = ("render", "ros", "train", "dev")
UV = Path(sys.prefix) / "bin" / "uv"


def _locked_versions(lock: dict, extras: tuple[str, ...]) -> dict[str, str]:
    """``{name: version}`` of every package the project with ``extras`` needs on this machine,
    walked through uv.lock's dependency graph (markers evaluated for this interpreter)."""
    packages = {canonicalize_name(p["name"]): p for p in lock["package"]}
    needed: dict[str, str] = {}
    todo: list[tuple[str, str | None]] = [(PROJECT, None), *((PROJECT, e) for e in extras)]
    seen: set[tuple[str, str | None]] = set()
    while todo:
        name, extra = todo.pop()
        if (name, extra) in seen:
            continue
        seen.add((name, extra))
        package = packages[canonicalize_name(name)]
        needed[canonicalize_name(name)] = package["version"]
        deps = (package.get("dependencies", []) if extra is None
                else package.get("optional-dependencies", {}).get(extra, []))
        for dep in deps:
            if "marker" in dep and not Marker(dep["marker"]).evaluate():
                continue
            todo.append((dep["name"], None))
            todo.extend((dep["name"], e) for e in dep.get("extra", []))
    return needed


def _installed_versions() -> dict[str, str]:
    return {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}


def test_every_installed_distribution_is_the_locked_version() -> None:
    lock = tomllib.loads((ROOT / "uv.lock").read_text())
    locked = _locked_versions(lock, SETUP_EXTRAS)
    installed = _installed_versions()
    assert "torch" in locked and "pytest" in locked and "rosbags" in locked
    wrong = {n: (installed.get(n), v) for n, v in locked.items() if installed.get(n) != v}
    assert not wrong, f"installed vs locked versions differ: {wrong}"
    extra = sorted(set(installed) - set(locked))
    assert not extra, f"installed but not in uv.lock: {extra}"


def test_lock_walk_follows_extras_and_markers() -> None:
    lock = {"package": [
        {"name": PROJECT, "version": "0.1.0", "dependencies": [{"name": "a"}],
         "optional-dependencies": {"x": [{"name": "b", "extra": ["fast"]}]}},
        {"name": "a", "version": "1.0",
         "dependencies": [{"name": "c", "marker": "sys_platform == 'nonexistent'"}]},
        {"name": "b", "version": "2.0", "optional-dependencies": {"fast": [{"name": "d"}]}},
        {"name": "c", "version": "3.0"},
        {"name": "d", "version": "4.0"},
    ]}
    assert _locked_versions(lock, ()) == {PROJECT: "0.1.0", "a": "1.0"}
    assert _locked_versions(lock, ("x",)) == {PROJECT: "0.1.0", "a": "1.0", "b": "2.0",
                                               "d": "4.0"}


def _scratch_project(tmp_path: Path) -> Path:
    (tmp_path / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "lock.sh", tmp_path / "scripts")
    for name in ("pyproject.toml", "uv.lock", "README.md"):
        shutil.copy(ROOT / name, tmp_path)
    return tmp_path


def _lock_check(project: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "UV": str(UV)}
    return subprocess.run(["bash", str(project / "scripts" / "lock.sh"), "--check"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)


@pytest.mark.skipif(not UV.exists(), reason="uv is not installed (scripts/setup.sh installs it)")
def test_lock_check_passes_on_the_committed_lock(tmp_path: Path) -> None:
    run = _lock_check(_scratch_project(tmp_path))
    assert run.returncode == 0, run.stderr
    assert "uv.lock matches pyproject.toml" in run.stderr


@pytest.mark.skipif(not UV.exists(), reason="uv is not installed (scripts/setup.sh installs it)")
def test_lock_check_fails_when_pyproject_gains_a_dependency(tmp_path: Path) -> None:
    project = _scratch_project(tmp_path)
    pyproject = project / "pyproject.toml"
    text = pyproject.read_text()
    assert '"numpy>=1.26",' in text
    # a package uv.lock does not hold (tqdm was the example until it became a dependency)
    pyproject.write_text(text.replace('"numpy>=1.26",', '"numpy>=1.26",\n    "colorama>=0.4",', 1))
    run = _lock_check(project)
    assert run.returncode == 1
    assert "does not match pyproject.toml" in run.stderr


def _apt_packages_in_setup() -> list[str]:
    text = (ROOT / "scripts" / "setup.sh").read_text()
    match = re.search(r"^APT_PACKAGES=\(([^)]*)\)", text, re.MULTILINE)
    assert match, "scripts/setup.sh has no APT_PACKAGES=(...) line"
    return match.group(1).split()


def test_readme_lists_the_debian_packages_setup_installs() -> None:
    packages = _apt_packages_in_setup()
    assert packages, "APT_PACKAGES is empty"
    readme = (ROOT / "README.md").read_text()
    match = re.search(r"Debian packages[^`]*`([^`]+)`", readme)
    assert match, "README.md names no Debian packages in backquotes"
    assert match.group(1).split() == packages


def test_setup_extras_are_the_documented_ones() -> None:
    text = (ROOT / "scripts" / "setup.sh").read_text()
    match = re.search(r"^EXTRAS=\(([^)]*)\)", text, re.MULTILINE)
    assert match and tuple(match.group(1).split()) == SETUP_EXTRAS
