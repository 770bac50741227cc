"""Compare what is installed in this interpreter with a pip-compile lock file (set-up drift).

    python scripts/lockcheck.py requirements/dev.lock      # exit 0 = matches, 1 = drift (listed)

Used by scripts/setup (to decide whether to reinstall) and by tests/test_lock.py (to fail when a
fresh set-up would not give what CI tested). Standard library only: it runs before anything else
is installed.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

#: Distributions that are not the product's dependencies: this project itself (installed editable
#: from the checkout, not from the lock), and pip, the installer that the venv brings. The service lock
#: does not name pip (nothing imports it), and calling it "not in the lock" made scripts/setup uninstall
#: the very pip it installs the project with (a fresh `./scripts/serve` died on "No module named pip").
#: A lock that does pin pip (dev.lock, for pip-tools) still has its version checked.
NOT_LOCKED = frozenset({"reachable-tubes", "pip"})

_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==([^\s;\\]+)")


def normalize(name: str) -> str:
    """PEP 503 name normalisation: `Foo_Bar.baz` -> `foo-bar-baz`."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path) -> dict[str, str]:
    """Package name (normalised) -> pinned version, from a pip-compile output file."""
    pins: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        match = _PIN.match(line.strip())
        if match:
            pins[normalize(match.group(1))] = match.group(2)
    if not pins:
        raise ValueError(f"{path}: no `name==version` pins found")
    return pins


def installed() -> dict[str, str]:
    """Package name (normalised) -> installed version, for this interpreter's environment."""
    found: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            found[normalize(name)] = dist.version
    return found


def drift(lock: dict[str, str], have: dict[str, str]) -> list[str]:
    """One line per difference: missing, other version, or installed but not in the lock."""
    problems = []
    for name, version in sorted(lock.items()):
        if name not in have:
            problems.append(f"missing: {name}=={version}")
        elif have[name] != version:
            problems.append(f"version: {name} is {have[name]}, the lock says {version}")
    for name in sorted(set(have) - set(lock) - NOT_LOCKED):
        problems.append(f"not in the lock: {name}=={have[name]}")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    problems = drift(read_lock(Path(argv[1])), installed())
    for line in problems:
        print(line)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
