"""Settings shared by every environment.

Values come from the environment. With neither ``DATABASE_URL`` nor ``CELERY_BROKER_URL``
set, Kinopsis runs embedded: SQLite (WAL, immediate transactions, busy timeout, so a small
crowd can write at once) and Celery tasks executed in-process.
"""

from __future__ import annotations

import os
from datetime import timedelta
from pathlib import Path

import dj_database_url
from csp.constants import NONE, SELF

BASE_DIR = Path(__file__).resolve().parents[2]
VAR_DIR = Path(os.environ.get("KINOPSIS_VAR_DIR", BASE_DIR / "var"))

SECRET_KEY = os.environ.get("DJANGO_SECRET_KEY", "kinopsis-insecure-local-key-do-not-use-in-production")
DEBUG = False
ALLOWED_HOSTS = [h for h in os.environ.get("DJANGO_ALLOWED_HOSTS", "127.0.0.1,localhost").split(",") if h]

INSTALLED_APPS = [
    "studies.admin_site.KinopsisAdminConfig",  # django.contrib.admin with the desk's site
    "django.contrib.auth",
    "django.contrib.contenttypes",
    "django.contrib.sessions",
    "django.contrib.messages",
    "django.contrib.staticfiles",
    "csp",
    "axes",
    "studies",
]

MIDDLEWARE = [
    "studies.metrics.MetricsMiddleware",  # outermost: every answer is counted and timed
    "django.middleware.security.SecurityMiddleware",
    "csp.middleware.CSPMiddleware",
    "whitenoise.middleware.WhiteNoiseMiddleware",
    "django.contrib.sessions.middleware.SessionMiddleware",
    "django.middleware.common.CommonMiddleware",
    "django.middleware.csrf.CsrfViewMiddleware",
    "django.contrib.auth.middleware.AuthenticationMiddleware",
    "django.contrib.messages.middleware.MessageMiddleware",
    "django.middleware.clickjacking.XFrameOptionsMiddleware",
    # Last, as django-axes asks: it turns a lockout raised during login into its 429 page.
    "axes.middleware.AxesMiddleware",
]
X_FRAME_OPTIONS = "DENY"

ROOT_URLCONF = "webapp.urls"
WSGI_APPLICATION = "webapp.wsgi.application"
ASGI_APPLICATION = "webapp.asgi.application"

TEMPLATES = [
    {
        "BACKEND": "django.template.backends.django.DjangoTemplates",
        "DIRS": [],
        "APP_DIRS": True,
        "OPTIONS": {
            "context_processors": [
                "django.template.context_processors.request",
                "django.contrib.auth.context_processors.auth",
                "django.contrib.messages.context_processors.messages",
            ],
        },
    },
]


# WAL lets readers proceed while one writer writes; IMMEDIATE takes the write lock at BEGIN so
# two writers queue on the busy timeout instead of failing with "database is locked" when one
# upgrades a read lock. Applied to every SQLite database, however it was named.
SQLITE_OPTIONS = {
    "transaction_mode": "IMMEDIATE",
    "timeout": 20,
    "init_command": "PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;",
}


def database_from_env(*, pool_default: int = 0) -> dict:
    """Return the default database: ``DATABASE_URL`` if set, else embedded SQLite.

    On PostgreSQL, ``KINOPSIS_DB_POOL`` (default ``pool_default``; 0: none) connections per
    process are pooled.

    A ``DATABASE_URL`` naming SQLite (``sqlite:///path``) gets the embedded default's tuning
    too; options the URL gives itself win.
    """
    url = os.environ.get("DATABASE_URL")
    if url:
        config = dj_database_url.parse(url, conn_max_age=60, conn_health_checks=True)
    else:
        VAR_DIR.mkdir(parents=True, exist_ok=True)
        config = {
            "ENGINE": "django.db.backends.sqlite3",
            "NAME": os.environ.get("KINOPSIS_SQLITE_PATH", str(VAR_DIR / "kinopsis.sqlite3")),
        }
    if config["ENGINE"].endswith("sqlite3"):
        # Persistent connections would keep a WAL reader open per thread for nothing.
        config["CONN_MAX_AGE"] = 0
        config["OPTIONS"] = {**SQLITE_OPTIONS, **config.get("OPTIONS", {})}
    pool = int(os.environ.get("KINOPSIS_DB_POOL", pool_default))
    if pool > 0 and config["ENGINE"].endswith("postgresql"):
        # Django's psycopg pool (at most ``pool`` connections per process). Under ASGI every
        # request runs its synchronous part in a thread of its own, so a persistent
        # connection (CONN_MAX_AGE) is never reused and each request would connect anew (a
        # server process forked and authenticated); the pool hands one request's connection
        # to the next. With health checks on, Django has the pool check each connection as
        # it is taken, so a restarted PostgreSQL costs a reconnect, not an error.
        config.update(CONN_MAX_AGE=0, CONN_HEALTH_CHECKS=True)
        config["OPTIONS"] = {
            **config.get("OPTIONS", {}),
            # A request waits for a free connection rather than fail: under a burst the pool
            # bounds how many queries run at once, and a late answer beats a 500.
            "pool": {"min_size": 1, "max_size": pool, "timeout": 45},
        }
    return config


DATABASES = {"default": database_from_env()}
DEFAULT_AUTO_FIELD = "django.db.models.BigAutoField"

AUTH_PASSWORD_VALIDATORS = [
    {"NAME": "django.contrib.auth.password_validation.UserAttributeSimilarityValidator"},
    {"NAME": "django.contrib.auth.password_validation.MinimumLengthValidator", "OPTIONS": {"min_length": 10}},
    {"NAME": "django.contrib.auth.password_validation.CommonPasswordValidator"},
    {"NAME": "django.contrib.auth.password_validation.NumericPasswordValidator"},
]

# Login throttling (django-axes): after 5 failures for one username from one address, that
# pair is locked out for 15 minutes (429), whatever the password; a success resets the count.
AUTHENTICATION_BACKENDS = [
    "axes.backends.AxesStandaloneBackend",
    "django.contrib.auth.backends.ModelBackend",
]
AXES_FAILURE_LIMIT = int(os.environ.get("KINOPSIS_LOGIN_FAILURE_LIMIT", "5"))
AXES_COOLOFF_TIME = timedelta(minutes=int(os.environ.get("KINOPSIS_LOGIN_COOLOFF_MINUTES", "15")))
AXES_LOCKOUT_PARAMETERS = [["username", "ip_address"]]
AXES_RESET_ON_SUCCESS = True
AXES_CLIENT_IP_CALLABLE = "studies.clients.request_client_address"
AXES_VERBOSE = False

LANGUAGE_CODE = "en-us"
TIME_ZONE = "UTC"
USE_I18N = True
USE_TZ = True

STATIC_URL = "/static/"
STATIC_ROOT = Path(os.environ.get("KINOPSIS_STATIC_ROOT", VAR_DIR / "static"))
MEDIA_URL = "/media/"
MEDIA_ROOT = Path(os.environ.get("KINOPSIS_MEDIA_ROOT", VAR_DIR / "media"))

# Media in an S3-compatible bucket when KINOPSIS_MEDIA_BUCKET names one (a contract), reached
# with boto3's own configuration (AWS_ENDPOINT_URL_S3, AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY,
# AWS_DEFAULT_REGION, ...); unset, the local folder MEDIA_ROOT (the embedded default).
KINOPSIS_MEDIA_BUCKET = os.environ.get("KINOPSIS_MEDIA_BUCKET", "")
# Participants' clips and posters from this base URL (a CDN in front of the bucket) instead of
# presigned bucket URLs; private files never go through it.
KINOPSIS_MEDIA_CDN_URL = os.environ.get("KINOPSIS_MEDIA_CDN_URL", "").rstrip("/")
# How long a presigned clip URL stays valid: longer than a participant's session.
KINOPSIS_MEDIA_URL_EXPIRY_S = int(os.environ.get("KINOPSIS_MEDIA_URL_EXPIRY_S", str(6 * 3600)))
# How long the presigned URL of a private file (report, export, motion database) an admin
# view hands to a permitted staff member stays valid.
KINOPSIS_MEDIA_PRIVATE_URL_EXPIRY_S = int(os.environ.get("KINOPSIS_MEDIA_PRIVATE_URL_EXPIRY_S", "300"))
# Where a worker keeps its local copies of stored files it reads by path (S3 only).
KINOPSIS_MEDIA_CACHE_DIR = Path(os.environ.get("KINOPSIS_MEDIA_CACHE_DIR", VAR_DIR / "media-cache"))
# On the filesystem, let the web server send media files: nginx's X-Accel-Redirect to this
# internal location (e.g. /protected-media/, see deploy/nginx.conf), or X-Sendfile (Apache,
# lighttpd) with KINOPSIS_MEDIA_X_SENDFILE=1. Unset, the app's own range-request view serves.
KINOPSIS_MEDIA_ACCEL_REDIRECT = os.environ.get("KINOPSIS_MEDIA_ACCEL_REDIRECT", "")
KINOPSIS_MEDIA_X_SENDFILE = os.environ.get("KINOPSIS_MEDIA_X_SENDFILE", "0") == "1"


def media_storage(bucket: str) -> dict:
    """``STORAGES["default"]``: the bucket ``bucket`` if given, else the folder ``MEDIA_ROOT``."""
    if not bucket:
        return {"BACKEND": "django.core.files.storage.FileSystemStorage"}
    return {
        "BACKEND": "studies.media_store.MediaS3Storage",
        "OPTIONS": {
            "bucket_name": bucket,
            "default_acl": None,  # the bucket's own (private) policy
            "querystring_auth": True,
            "querystring_expire": KINOPSIS_MEDIA_URL_EXPIRY_S,
            "signature_version": "s3v4",
            "file_overwrite": False,  # an upload under a taken name gets a new one, as on disk
            "addressing_style": os.environ.get("KINOPSIS_MEDIA_ADDRESSING_STYLE") or None,
        },
    }


def media_origins(bucket: str, *, cdn_url: str = "", environ=os.environ) -> list[str]:
    """The origins participants' browsers load media from in S3 mode (for the CSP), else none.

    The CDN's if set, and the bucket's: the S3 endpoint's (``AWS_ENDPOINT_URL_S3`` or
    ``AWS_ENDPOINT_URL``) in path and virtual-host style, or AWS's own hosts for the bucket.
    """
    from urllib.parse import urlsplit

    if not bucket:
        return []
    origins = []
    if cdn_url:
        parts = urlsplit(cdn_url)
        origins.append(f"{parts.scheme}://{parts.netloc}")
    endpoint = environ.get("AWS_ENDPOINT_URL_S3") or environ.get("AWS_ENDPOINT_URL")
    if endpoint:
        parts = urlsplit(endpoint)
        origins.append(f"{parts.scheme}://{parts.netloc}")
        if environ.get("KINOPSIS_MEDIA_ADDRESSING_STYLE") != "path":
            origins.append(f"{parts.scheme}://{bucket}.{parts.netloc}")
    else:
        region = environ.get("AWS_DEFAULT_REGION") or environ.get("AWS_REGION") or "us-east-1"
        origins += [f"https://{bucket}.s3.amazonaws.com", f"https://{bucket}.s3.{region}.amazonaws.com"]
    return list(dict.fromkeys(origins))


STORAGES = {
    "default": media_storage(KINOPSIS_MEDIA_BUCKET),
    "staticfiles": {"BACKEND": "whitenoise.storage.CompressedStaticFilesStorage"},
}
MEDIA_ORIGINS = media_origins(KINOPSIS_MEDIA_BUCKET, cdn_url=KINOPSIS_MEDIA_CDN_URL)
FILE_UPLOAD_MAX_MEMORY_SIZE = 5 * 1024 * 1024
DATA_UPLOAD_MAX_MEMORY_SIZE = 5 * 1024 * 1024
KINOPSIS_MAX_VIDEO_UPLOAD = 200 * 1024 * 1024
KINOPSIS_MAX_MOCAP_UPLOAD = 200 * 1024 * 1024
# Enrolment abuse: at most this many participants per study from one client address (0 = no
# limit; a worker id can enrol once per study regardless). Off on a laptop, where the whole
# crowd of a pilot may come from one machine; on in production (see production.py).
KINOPSIS_MAX_ENROL_PER_IP = int(os.environ.get("KINOPSIS_MAX_ENROL_PER_IP", "0"))
# A Prometheus scraper sends "Authorization: Bearer <token>" for /metrics (staff may log in).
KINOPSIS_METRICS_TOKEN = os.environ.get("KINOPSIS_METRICS_TOKEN", "")
# Reverse proxies in front of the app that append to X-Forwarded-For (0: gunicorn faces the
# participants and REMOTE_ADDR is theirs). Only trusted hops count, so the header cannot be forged.
KINOPSIS_PROXY_HOPS = int(os.environ.get("KINOPSIS_PROXY_HOPS", "0"))
# The same per subnet (/24 for IPv4, /64 for IPv6): one host hands out many addresses.
KINOPSIS_MAX_ENROL_PER_SUBNET = int(os.environ.get("KINOPSIS_MAX_ENROL_PER_SUBNET", "0"))
# Where a participant's browser may post the completion code: MTurk's production and sandbox
# sites, plus origins listed here (space-separated, e.g. a lab's own MTurk-like front end).
KINOPSIS_TURK_SUBMIT_HOSTS = ["https://www.mturk.com", "https://workersandbox.mturk.com"] + [
    o.rstrip("/") for o in os.environ.get("KINOPSIS_TURK_SUBMIT_ORIGINS", "").split() if o
]
# Origins besides MTurk's that may show participant pages in a frame (space-separated; each
# study can add its own in the admin). A contract: outside checks set it.
KINOPSIS_FRAME_ANCESTORS = [
    o.rstrip("/") for o in os.environ.get("KINOPSIS_FRAME_ANCESTORS", "").split() if o
]
# An answer that reaches the server sooner after the trial was served than the clip lasts,
# less this tolerance (network and clock slack), cannot have followed a viewing: refused.
KINOPSIS_ANSWER_TOLERANCE_S = float(os.environ.get("KINOPSIS_ANSWER_TOLERANCE_S", "0.25"))

# Simulated studies per sample size when computing a study's power (analysis.power).
KINOPSIS_POWER_SIMULATIONS = int(os.environ.get("KINOPSIS_POWER_SIMULATIONS", "100"))

# Content Security Policy on every response (django-csp). No inline script anywhere; inline
# style attributes are allowed because Django's admin writes some. Pages that differ (the
# participant pages' framing, the sandboxed report) adjust it per view.
CONTENT_SECURITY_POLICY = {
    "DIRECTIVES": {
        "default-src": [SELF],
        "script-src": [SELF],
        "style-src": [SELF, "'unsafe-inline'"],
        "img-src": [SELF, "data:", *MEDIA_ORIGINS],
        "media-src": [SELF, *MEDIA_ORIGINS],
        "connect-src": [SELF],
        "font-src": [SELF],
        "object-src": [NONE],
        "base-uri": [NONE],
        "form-action": [SELF],
        "frame-ancestors": [NONE],
    }
}

# Celery: with no broker configured, tasks run in-process (the embedded default).
CELERY_BROKER_URL = os.environ.get("CELERY_BROKER_URL", "")
CELERY_TASK_ALWAYS_EAGER = not CELERY_BROKER_URL
CELERY_BROKER_URL = CELERY_BROKER_URL or "memory://localhost/"  # never contacted while eager
CELERY_TASK_EAGER_PROPAGATES = True
# Without a broker, seed_demo renders a study's clips over this many forked processes
# (studies.services.local_render; 0: the cores, at most 4).
KINOPSIS_LOCAL_RENDER_WORKERS = int(os.environ.get("KINOPSIS_LOCAL_RENDER_WORKERS", "0"))
CELERY_RESULT_BACKEND = os.environ.get("CELERY_RESULT_BACKEND") or None
CELERY_TASK_ACKS_LATE = True
CELERY_TASK_REJECT_ON_WORKER_LOST = True
CELERY_WORKER_PREFETCH_MULTIPLIER = 1
CELERY_TASK_DEFAULT_QUEUE = "default"
CELERY_TASK_ROUTES = {"kinopsis.synthesis.*": {"queue": "synthesis"}}
CELERY_BROKER_CONNECTION_RETRY_ON_STARTUP = True
CELERY_TASK_SERIALIZER = "json"
CELERY_ACCEPT_CONTENT = ["json"]
# Periodic work, sent by one scheduler (the compose file's `beat` service: `celery -A webapp
# beat`), never by each worker. Each task takes its period's lease in the database before it
# works (studies.services.leases), so a second scheduler cannot make it run twice. A tick
# that no worker took within its period expires: a worker back from an outage does not
# replay the ticks it missed.
KINOPSIS_REQUEUE_EVERY_S = float(os.environ.get("KINOPSIS_REQUEUE_EVERY_S", "30"))
CELERY_BEAT_SCHEDULE = {
    "requeue-pending": {
        "task": "kinopsis.dispatch.requeue_pending",
        "schedule": KINOPSIS_REQUEUE_EVERY_S,
        "options": {"expires": KINOPSIS_REQUEUE_EVERY_S},
    },
}
CELERY_BEAT_SCHEDULE_FILENAME = str(VAR_DIR / "celerybeat-schedule")

LOGIN_URL = "/admin/login/"

LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "handlers": {"console": {"class": "logging.StreamHandler"}},
    "root": {"handlers": ["console"], "level": os.environ.get("KINOPSIS_LOG_LEVEL", "WARNING")},
}

# Recruitment through the platforms' APIs (studies.services.mturk_api): the public https origin
# the HIT's ExternalQuestion points at. MTurk credentials come from boto3's own configuration.
KINOPSIS_PUBLIC_URL = os.environ.get("KINOPSIS_PUBLIC_URL", "").rstrip("/")
