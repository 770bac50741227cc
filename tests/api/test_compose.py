"""docker-compose.yml and the Dockerfile it builds: parsed here, and checked by `docker compose config`
where the compose plugin exists, else by Debian's docker-compose 1.29 (which `scripts/setup --dev`
installs), whose schema is the stricter of the two."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())


def test_services_healthchecks_and_volumes(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert {"redis", "api", "worker", "postgres"} <= set(services)
    for name in ("redis", "api", "worker", "postgres"):
        test = services[name]["healthcheck"]["test"]
        assert test and test[0] in ("CMD", "CMD-SHELL"), name
    assert services["postgres"]["profiles"] == ["postgres"]
    for name in ("redis", "api", "worker"):
        assert "profiles" not in services[name], f"{name} must start without a profile"
    for name in ("api", "worker"):
        svc = services[name]
        assert "tubes-data:/data" in svc["volumes"]  # the job store survives the containers
        env = svc["environment"]
        assert env["REDIS_URL"].startswith("redis://redis:")
        assert env["DATABASE_URL"].startswith("${DATABASE_URL:-sqlite:////data/")
        assert svc["depends_on"]["redis"]["condition"] == "service_healthy"
        # Depending on a profiled service breaks `up` without that profile on Compose 1.x.
        assert set(svc["depends_on"]) == {"redis"}
    assert set(compose["volumes"]) >= {"tubes-data", "redis-data", "pg-data"}
    assert "redis-data:/data" in services["redis"]["volumes"]


def test_commands_match_the_code(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert services["api"]["command"][:2] == ["tubes", "serve"]
    command = services["worker"]["command"]
    assert command[:4] == ["celery", "-A", "worker.celery_app", "worker"]
    from app.config import Settings

    queue = Settings.model_fields["queue"].default
    assert f"--queues={queue}" in command and services["worker"]["environment"]["TUBES_QUEUE"] == queue
    from worker.celery_app import create_celery_app  # the module the -A option names

    assert create_celery_app().main == "tubes-worker"


def test_the_dockerfile_builds_what_compose_runs(compose: dict[str, Any]) -> None:
    dockerfile = (REPO / "Dockerfile").read_text()
    assert compose["services"]["api"]["build"] == "." and compose["services"]["worker"]["build"] == "."
    assert '"tubes", "serve", "--host", "0.0.0.0"' in dockerfile
    for path in ("app", "worker", "web", "pyproject.toml"):
        assert f"COPY {path}" in dockerfile and (REPO / path).exists(), path
    assert "USER tubes" in dockerfile and "HEALTHCHECK" in dockerfile


def _compose_command() -> list[str] | None:
    docker = shutil.which("docker")
    if docker and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0:
        return [docker, "compose"]
    legacy = shutil.which("docker-compose")
    return [legacy] if legacy else None


def test_docker_compose_config_accepts_it() -> None:
    command = _compose_command()
    if command is None:
        pytest.skip("neither the docker compose plugin nor docker-compose is installed here")
    for args in ([], ["--profile", "postgres"]):
        res = subprocess.run(
            [*command, "-f", str(REPO / "docker-compose.yml"), *args, "config", "--quiet"],
            capture_output=True,
            text=True,
            cwd=REPO,
        )
        assert res.returncode == 0, res.stderr
        assert "WARNING" not in res.stderr, res.stderr


def test_docker_compose_config_rejects_a_broken_file(tmp_path: Path) -> None:
    # The check above means something only if the validator refuses a bad file.
    command = _compose_command()
    if command is None:
        pytest.skip("neither the docker compose plugin nor docker-compose is installed here")
    good = (REPO / "docker-compose.yml").read_text()
    broken = good.replace("    restart: unless-stopped\n", "    restart: unless-stopped\n    no_such_option: 1\n", 1)
    assert broken != good
    (tmp_path / "docker-compose.yml").write_text(broken)
    res = subprocess.run([*command, "config", "--quiet"], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode != 0
