"""The compose file describes stateless web replicas: read it as compose would.

(Docker cannot pull images here, so these tests read the file; they fail when a change
brings back what keeps replicas from scaling: migrations in the web command, a host port per
replica, a health check that does not reach the database.)
"""

from __future__ import annotations

import re

import pytest
import yaml

from tests.support.processes import ROOT


@pytest.fixture(scope="module")
def services() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())["services"]


def test_migrations_run_once_before_web_and_worker(services):
    assert "migrate" in services["migrate"]["command"]
    assert services["migrate"]["restart"] == "no"
    for name in ("web", "worker"):
        assert "migrate" not in str(services[name].get("command", "")), name
        assert services[name]["depends_on"]["migrate"] == {"condition": "service_completed_successfully"}


def test_web_replicas_scale_behind_one_proxy(services):
    # A host port on `web` would make `--scale web=2` fail with "port is already allocated".
    assert "ports" not in services["web"]
    assert services["proxy"]["ports"] == ["8000:8080"]
    conf = (ROOT / "deploy" / "nginx.conf").read_text()
    assert re.search(r"server\s+web:8000\b", conf)
    assert "proxy_pass http://kinopsis_web;" in conf
    assert "X-Forwarded-For" in conf
    # The proxy is one hop: the settings must believe exactly its X-Forwarded-For.
    assert services["web"]["environment"]["KINOPSIS_PROXY_HOPS"] == "${KINOPSIS_PROXY_HOPS:-1}"


def test_web_health_check_reaches_the_database(services):
    assert "/healthz" in " ".join(services["web"]["healthcheck"]["test"])
    assert services["proxy"]["depends_on"]["web"] == {"condition": "service_healthy"}


def test_every_app_service_shares_one_configuration(services):
    env = services["migrate"]["environment"]
    for name in ("web", "worker"):
        assert services[name]["environment"] == env, name
    assert env["DJANGO_SECRET_KEY"].startswith("${DJANGO_SECRET_KEY:?")
    assert services["beat"]["environment"] == env


def test_media_go_to_a_bucket_from_one_file_or_through_the_proxy(services):
    # deploy/s3.env, when present, configures S3 media for every app service alike; the
    # environment must not set the bucket too (compose lets `environment` win over the file).
    for name in ("migrate", "web", "worker", "beat"):
        assert services[name]["env_file"] == [{"path": "./deploy/s3.env", "required": False}], name
        assert not any(k.startswith(("KINOPSIS_MEDIA_BUCKET", "AWS_")) for k in services[name]["environment"])
    example = (ROOT / "deploy" / "s3.env.example").read_text()
    assert "KINOPSIS_MEDIA_BUCKET=" in example and "AWS_ENDPOINT_URL_S3=" in example
    assert "deploy/s3.env" in (ROOT / ".gitignore").read_text().split()  # secrets stay out of git
    # On the filesystem the proxy sends clips itself: it sees the media volume where its
    # internal location points, and the app is told to hand transfers to it.
    assert "media:/data/media:ro" in services["proxy"]["volumes"]
    conf = (ROOT / "deploy" / "nginx.conf").read_text()
    assert re.search(r"location /protected-media/ \{\s*internal;\s*alias /data/media/;", conf)
    assert services["web"]["environment"]["KINOPSIS_MEDIA_ACCEL_REDIRECT"].endswith(":-/protected-media/}")
