"""A web or worker process starts without the analysis stack (pandas, scipy, statsmodels).

Every Django process (the server, each worker, every ``manage.py`` command of ``make demo``)
loads the admin and the URLs at start-up; importing the analysis libraries there cost about
5 s per process on this machine. They are imported where an export, a report or a power
simulation needs them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("pandas", "scipy", "statsmodels", "sklearn", "pingouin", "krippendorff", "numba")

PROBE = """
import json, sys
import django
django.setup()
from django.urls import get_resolver
get_resolver().url_patterns  # the whole URL configuration, admin included
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in %r and "." not in m)))
"""


def test_django_start_up_loads_no_analysis_library(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL",)}
    env.update(DJANGO_SETTINGS_MODULE="webapp.settings.local", KINOPSIS_VAR_DIR=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "-c", PROBE % (HEAVY,)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
