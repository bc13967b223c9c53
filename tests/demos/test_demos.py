"""The teaching demos of demos/ (jupytext percent scripts, run as plain Python) run in their
quick mode (FDEM_DEMO_QUICK=1) and pass their own checks: the single CIE dissipates G_C A in
modes I and II and the Eq. 9 critical energy in mixed mode; the layered column follows Eq. 3;
the crushed sphere fails with its energy balance closed; the Weibull fit recovers a known m;
the convergence study runs its coarse cases, each with its energy balance closed; the
Weibull study fits its coarse campaign with no strength truncated."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

DEMOS = Path(__file__).resolve().parents[2] / "demos"


@pytest.mark.parametrize("name", ["cohesive_law_single_cie.py", "penalty_factor_study.py", "crushing_a_sphere.py", "crush_convergence.py",
                                  "weibull_analysis.py", "weibull_study.py"])
def test_demo_runs_in_quick_mode_and_passes_its_checks(name, tmp_path):
    env = {**os.environ, "FDEM_DEMO_QUICK": "1", "FDEM_DEMO_OUT": str(tmp_path)}
    p = subprocess.run([sys.executable, str(DEMOS / name)], capture_output=True, text=True, timeout=3600, env=env,  # only a hang fails on it (a loaded machine)
                       cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-1500:] + p.stderr[-1500:]
    assert "checks passed" in p.stdout
    assert any(f.suffix == ".png" for f in tmp_path.rglob("*.png"))
