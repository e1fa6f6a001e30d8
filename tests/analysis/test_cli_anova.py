"""``python -m analysis anova`` as a user runs it: a subprocess, JSON on stdout."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin
import pytest

ROOT = Path(__file__).resolve().parents[2]
KEYS = [
    "source",
    "df1",
    "df2",
    "F",
    "p_unc",
    "eps",
    "df1_gg",
    "df2_gg",
    "p_gg",
    "n2",
    "np2",
    "ges",
    "ss",
    "ss_error",
]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "analysis", "anova", *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture(scope="module")
def anxiety_csv(oracles_dir, tmp_path_factory) -> Path:
    wide = pd.read_csv(oracles_dir / "anxiety.csv")
    path = tmp_path_factory.mktemp("cli") / "anxiety_long.csv"
    wide.melt(id_vars=["id", "group"], var_name="time", value_name="score").to_csv(path, index=False)
    return path


def test_prints_the_oracle_as_json(anxiety_csv):
    done = _run(anxiety_csv, "--dv", "score", "--within", "time", "--between", "group", "--subject", "id")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert list(out) == ["design", "ss_type", "effects", "sphericity", "n", "dropped"]
    assert [list(e) for e in out["effects"]] == [KEYS] * 3
    effects = {e["source"]: e for e in out["effects"]}
    assert list(effects) == ["group", "time", "interaction"]
    assert round(effects["group"]["F"], 4) == 4.3518
    assert round(effects["time"]["F"], 4) == 394.9095
    assert round(effects["interaction"]["F"], 4) == 110.1876
    assert effects["group"]["eps"] is None
    assert round(effects["time"]["eps"], 5) == 0.89577
    assert f"{effects['interaction']['p_gg']:.2e}" == "1.97e-29"
    assert round(effects["group"]["ges"], 5) == 0.16836
    assert list(out["sphericity"]) == ["W", "chi2", "df", "p"]
    assert round(out["sphericity"]["W"], 5) == 0.88364
    assert round(out["sphericity"]["p"], 6) == 0.079193


def test_correction_and_alpha_options(tmp_path):
    path = tmp_path / "mixed.csv"
    pingouin.read_dataset("mixed_anova").to_csv(path, index=False)
    args = ["--dv", "Scores", "--within", "Time", "--between", "Group", "--subject", "Subject"]
    never = json.loads(_run(path, *args, "--correction", "never").stdout)
    always = json.loads(_run(path, *args, "--correction", "always", "--alpha", "0.1").stdout)
    # the table always reports the corrected columns; only the decision differs
    assert never["effects"][1]["p_gg"] == pytest.approx(always["effects"][1]["p_gg"])
    assert round(always["effects"][1]["p_gg"], 5) == 0.02044
    bad = _run(path, *args, "--alpha", "2")
    assert bad.returncode == 2 and bad.stderr.strip() == "error: alpha must be in (0, 1), got 2.0"


@pytest.mark.parametrize(
    ("frame", "message"),
    [
        (lambda d: d.drop(columns=["Scores"]), "error: dv: no column 'Scores' in data"),
        (lambda d: d[d["Group"] == "Control"], "only one group"),
        (lambda d: d.assign(Scores=d["Scores"].astype(str) + "x"), "must be numeric"),
    ],
)
def test_bad_input_is_one_line(tmp_path, frame, message):
    path = tmp_path / "bad.csv"
    frame(pingouin.read_dataset("mixed_anova")).to_csv(path, index=False)
    done = _run(path, "--dv", "Scores", "--within", "Time", "--between", "Group", "--subject", "Subject")
    assert done.returncode == 2
    assert done.stdout == ""
    assert len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr and message in done.stderr


def test_missing_cell_policy(tmp_path):
    path = tmp_path / "nan.csv"
    df = pingouin.read_dataset("mixed_anova")
    df.iloc[[4], 0] = float("nan")
    df.to_csv(path, index=False)
    args = ["--dv", "Scores", "--within", "Time", "--between", "Group", "--subject", "Subject"]
    assert _run(path, *args).returncode == 0  # listwise by default
    done = _run(path, *args, "--nan-policy", "raise")
    assert done.returncode == 2 and "missing cell" in done.stderr


def test_missing_file():
    done = _run("/nonexistent/data.csv", "--dv", "a", "--within", "b", "--between", "c", "--subject", "d")
    assert done.returncode == 2 and "no such file" in done.stderr


def test_factor_levels_that_look_missing_or_numeric_stay_levels(tmp_path):
    """A level "None", subject ids "007" and "7" are text; "NA" in the DV is a missing cell."""
    rows, noise = [], iter(np.random.default_rng(4).normal(size=18))
    for i, subject in enumerate(["007", "7", "s3", "s4", "s5", "s6"]):
        group = "None" if i % 2 == 0 else "NA"
        for level, shift in (("a", 0.0), ("b", 1.0), ("c", 2.5)):
            rows.append(
                {"subject": subject, "group": group, "time": level, "y": i * 0.3 + shift + next(noise)}
            )
    frame = pd.DataFrame(rows).astype({"y": object})
    frame.loc[(frame["subject"] == "s6") & (frame["time"] == "b"), "y"] = "NA"
    path = tmp_path / "levels.csv"
    frame.to_csv(path, index=False)
    done = _run(path, "--dv", "y", "--within", "time", "--between", "group", "--subject", "subject")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["n"]["per_group"] == {"NA": 2, "None": 3}  # s6 dropped listwise, 007 and 7 kept apart
    assert out["dropped"][0]["subject"] == "s6"
