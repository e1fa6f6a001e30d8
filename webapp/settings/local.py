"""The embedded default for a laptop: the demo, a pilot study."""
# ruff: noqa: F403, F405

from .base import *  # noqa: F403

DEBUG = os.environ.get("DJANGO_DEBUG", "0") == "1"  # noqa: F405
