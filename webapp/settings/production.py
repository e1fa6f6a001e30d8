"""Production: secrets from the environment with no default, so a missing one fails at start."""
# ruff: noqa: F403, F405

from django.core.exceptions import ImproperlyConfigured  # noqa: E402

from .base import *  # noqa: F403

SECRET_KEY = os.environ.get("DJANGO_SECRET_KEY", "")  # noqa: F405
if not SECRET_KEY:
    raise ImproperlyConfigured("DJANGO_SECRET_KEY must be set in production (no default).")
DEBUG = False
# Pooled connections (see base.database_from_env): ASGI workers reuse no persistent ones.
DATABASES = {"default": database_from_env(pool_default=8)}  # noqa: F405
ALLOWED_HOSTS = [h for h in os.environ.get("DJANGO_ALLOWED_HOSTS", "").split(",") if h]  # noqa: F405
CSRF_TRUSTED_ORIGINS = [
    o
    for o in os.environ.get("DJANGO_CSRF_TRUSTED_ORIGINS", "").split(",")
    if o  # noqa: F405
]
# X-Forwarded-Proto is believed only when a proxy we run sets it (KINOPSIS_PROXY_HOPS > 0):
# facing clients directly, anyone could write the header and pass as HTTPS.
if KINOPSIS_PROXY_HOPS > 0:  # noqa: F405
    SECURE_PROXY_SSL_HEADER = ("HTTP_X_FORWARDED_PROTO", "https")
SECURE_SSL_REDIRECT = os.environ.get("DJANGO_SECURE_SSL_REDIRECT", "1") == "1"  # noqa: F405
SESSION_COOKIE_SECURE = True
CSRF_COOKIE_SECURE = True
SECURE_HSTS_SECONDS = int(os.environ.get("DJANGO_HSTS_SECONDS", "31536000"))  # noqa: F405
SECURE_HSTS_INCLUDE_SUBDOMAINS = True
SECURE_HSTS_PRELOAD = True
SECURE_CONTENT_TYPE_NOSNIFF = True
SECURE_REFERRER_POLICY = "same-origin"
X_FRAME_OPTIONS = "DENY"
STORAGES = {
    "default": STORAGES["default"],  # noqa: F405  (the folder, or the bucket: see base.py)
    # Hashed names from the manifest written by collectstatic (at image build time); a file
    # missing from it falls back to its plain name instead of failing every page with a 500.
    "staticfiles": {"BACKEND": "studies.staticfiles.ForgivingManifestStaticFilesStorage"},
}
# Enough for a lab whose participants share a campus NAT, too few to fill a study alone.
KINOPSIS_MAX_ENROL_PER_IP = int(os.environ.get("KINOPSIS_MAX_ENROL_PER_IP", "20"))  # noqa: F405
KINOPSIS_MAX_ENROL_PER_SUBNET = int(os.environ.get("KINOPSIS_MAX_ENROL_PER_SUBNET", "60"))  # noqa: F405
LOGGING["root"]["level"] = os.environ.get("KINOPSIS_LOG_LEVEL", "INFO")  # noqa: F405
WHITENOISE_USE_FINDERS = True  # serve static files even before collectstatic (never a 500)
