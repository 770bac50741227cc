"""The lock files are what a fresh set-up installs: no drift, no stale pins, hashes everywhere."""

from __future__ import annotations

import re
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
import lockcheck  # noqa: E402

DEV_LOCK = REPO / "requirements" / "dev.lock"
SERVICE_LOCK = REPO / "requirements" / "service.lock"


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def _requirements(group: str | None) -> list[Requirement]:
    project = _pyproject()["project"]
    raw = project["dependencies"] if group is None else project["optional-dependencies"][group]
    return [Requirement(r) for r in raw]


def test_installed_environment_is_the_dev_lock() -> None:
    """Set-up drift: this venv must hold exactly the dev lock (what CI tested)."""
    problems = lockcheck.drift(lockcheck.read_lock(DEV_LOCK), lockcheck.installed())
    assert not problems, "the environment differs from requirements/dev.lock:\n" + "\n".join(problems)


def test_drift_check_sees_every_kind_of_difference() -> None:
    lock = {"numpy": "2.0.0", "scipy": "1.0.0"}
    have = {"numpy": "2.0.1", "extra-pkg": "1.0", "reachable-tubes": "0.1.0"}
    problems = lockcheck.drift(lock, have)
    assert any(p.startswith("version: numpy") for p in problems)
    assert any(p.startswith("missing: scipy") for p in problems)
    assert any(p.startswith("not in the lock: extra-pkg") for p in problems)
    assert not any("reachable-tubes" in p for p in problems)  # the project itself is editable


def test_the_installer_is_never_called_extra() -> None:
    """service.lock names no pip; set-up must not uninstall the pip it then installs the project with."""
    service = lockcheck.read_lock(SERVICE_LOCK)
    assert "pip" not in service
    assert lockcheck.drift(service, {**service, "pip": "23.2.1"}) == []
    # ...while a lock that pins pip (the dev lock, for pip-tools) still has its version checked.
    dev = lockcheck.read_lock(DEV_LOCK)
    assert any(p.startswith("version: pip") for p in lockcheck.drift(dev, {**dev, "pip": "0.1"}))


@pytest.mark.parametrize(("lock", "groups"), [(SERVICE_LOCK, [None]), (DEV_LOCK, [None, "dev"])])
def test_every_declared_dependency_is_pinned_within_its_range(lock: Path, groups: list[str | None]) -> None:
    """A lock older than pyproject.toml (a dependency added or a range moved) fails here."""
    pins = lockcheck.read_lock(lock)
    for group in groups:
        for req in _requirements(group):
            name = lockcheck.normalize(req.name)
            assert name in pins, f"{req.name} is in pyproject.toml but not in {lock.name}: run scripts/lock"
            assert req.specifier.contains(pins[name], prereleases=True), (
                f"{lock.name} pins {name}=={pins[name]}, outside pyproject's {req.specifier}: run scripts/lock"
            )
    build = _pyproject()["build-system"]["requires"]
    for raw in build:
        req = Requirement(raw)
        assert req.specifier.contains(pins[lockcheck.normalize(req.name)]), f"build requirement {raw}"


def test_product_card_packages_have_a_major_upper_bound() -> None:
    for req in _requirements(None) + _requirements("dev"):
        assert any(spec.operator == "<" for spec in req.specifier), f"{req} has no upper bound"


@pytest.mark.parametrize("lock", [SERVICE_LOCK, DEV_LOCK])
def test_every_pin_carries_hashes(lock: Path) -> None:
    entries = re.split(r"\n(?=[A-Za-z0-9])", lock.read_text())
    pinned = [e for e in entries if "==" in e.split("\n", 1)[0]]
    assert pinned
    for entry in pinned:
        assert "--hash=sha256:" in entry, f"no hash for {entry.splitlines()[0]}"


def test_service_runs_what_the_tests_ran() -> None:
    dev, service = lockcheck.read_lock(DEV_LOCK), lockcheck.read_lock(SERVICE_LOCK)
    assert set(service) <= set(dev)
    assert {n: v for n, v in service.items() if dev[n] != v} == {}


def test_setup_is_quick_and_touches_nothing_when_nothing_changed() -> None:
    before = sorted((REPO / ".venv").glob(".installed-*"))
    assert before, "the venv was not made by scripts/setup"
    mtimes = [p.stat().st_mtime for p in before]
    t0 = time.perf_counter()
    subprocess.run([str(REPO / "scripts" / "setup"), "--dev"], check=True, capture_output=True, timeout=120)
    elapsed = time.perf_counter() - t0
    after = sorted((REPO / ".venv").glob(".installed-*"))
    assert after == before and [p.stat().st_mtime for p in after] == mtimes
    assert elapsed < 10, f"an up-to-date set-up took {elapsed:.1f} s"
