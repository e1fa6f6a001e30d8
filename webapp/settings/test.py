"""Test settings: only what makes tests fast and isolated."""
# ruff: noqa: F403, F405

import tempfile

from .base import *  # noqa: F403

PASSWORD_HASHERS = ["django.contrib.auth.hashers.MD5PasswordHasher"]
# A Celery worker started by a test gets the same folder through the environment.
MEDIA_ROOT = Path(os.environ.get("KINOPSIS_TEST_MEDIA_ROOT") or tempfile.mkdtemp(prefix="kinopsis-media-"))  # noqa: F405
STORAGES = {  # no manifest needed in tests
    "default": STORAGES["default"],  # noqa: F405  (the folder, or the bucket: see base.py)
    "staticfiles": {"BACKEND": "django.contrib.staticfiles.storage.StaticFilesStorage"},
}

# Tasks run in-process in tests unless a test starts a real worker on the Redis broker. That
# worker sends the tasks its own tasks start (study 2's renders, once its runs are done) to
# the broker too, as a production worker does, rather than running them inside the task.
CELERY_TASK_ALWAYS_EAGER = os.environ.get("KINOPSIS_TEST_WORKER") != "1"  # noqa: F405

if DATABASES["default"]["ENGINE"].endswith("sqlite3"):  # noqa: F405
    # A file, not :memory:, so the live-server concurrency tests exercise WAL and the
    # busy timeout exactly as the embedded default does.
    DATABASES["default"]["TEST"] = {  # noqa: F405
        "NAME": str(Path(tempfile.gettempdir()) / f"kinopsis-test-{os.getpid()}.sqlite3")  # noqa: F405
    }

STATIC_ROOT = Path(tempfile.mkdtemp(prefix="kinopsis-static-"))  # noqa: F405
