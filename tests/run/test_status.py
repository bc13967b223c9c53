"""The status line of a run without a progress bar (fdem.run.status): when it is written, and
the rate and time to the stage's bound it reports."""
from datetime import datetime

from fdem import config
from fdem.experiments import explicit_run
from fdem.run.status import StatusLog, duration


def test_a_line_every_interval_with_the_rate_since_the_last_one_and_the_time_to_the_bound():
    t = [0.0]
    lines = []
    log = StatusLog(every_s=600.0, clock=lambda: t[0], write=lines.append, now=lambda: datetime(2026, 12, 18, 1, 2, 3), label="results/tx")
    assert log.update("consolidate", 0, 2, step=0, started=0, end=100_000) is None  # the stage begins: no rate yet
    t[0] = 599.0
    assert log.update("consolidate", 0, 2, step=5_990, started=0, end=100_000) is None  # before the interval
    t[0] = 600.0
    line = log.update("consolidate", 0, 2, step=6_000, started=0, end=100_000)
    # 6,000 steps in 600 s: 10 steps/s, 94,000 steps to the bound: 9,400 s
    assert line == "[01:02:03] results/tx: stage 1/2 consolidate: step 6,000 of at most 100,000 (6.0 %), 10.0 steps/s, ~2 h 36 min to the bound"
    t[0] = 1500.0
    line = log.update("consolidate", 0, 2, step=24_000, started=0, end=100_000)  # 18,000 steps in 900 s since the last
    assert line.endswith("step 24,000 of at most 100,000 (24.0 %), 20.0 steps/s, ~1 h 03 min to the bound")
    t[0] = 1600.0
    assert log.update("shear", 1, 2, step=30_000, started=30_000, end=float("inf")) is None  # a new stage starts its count
    t[0] = 2200.0
    assert log.update("shear", 1, 2, step=33_000, started=30_000, end=float("inf")).endswith("stage 2/2 shear: step 3,000, 5.0 steps/s")
    assert len(lines) == 3
    assert [duration(s) for s in (40.4, 420, 7500, float("inf"))] == ["40 s", "7 min", "2 h 05 min", "?"]


def test_a_run_without_the_progress_bar_writes_its_status_lines(tmp_path, capsys):
    fast = ["mesh.h=0.02", "mesh.order=1", "time.duration=2e-6", "output.field_interval=-1"]
    cfg = config.load(explicit_run.CONTACT_RUN, overrides=fast)
    r = explicit_run.Run.from_config(cfg, name="contact")
    r.status_seconds = 0.0  # every advance
    explicit_run.execute(r, cfg, tmp_path / "quiet", "contact", progress=False)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if f"{tmp_path / 'quiet'}: stage 1/1 run: step" in ln]
    assert lines and all("steps/s" in ln and "of at most" in ln for ln in lines)
    assert lines[-1].split("step ")[1].startswith(f"{r.step:,} of at most")  # the last advance ended the stage
    r2 = explicit_run.Run.from_config(cfg, name="contact")
    r2.status_seconds = 0.0
    explicit_run.execute(r2, cfg, tmp_path / "bar", "contact", progress=None)  # the bar decides (none here): no lines
    assert "stage 1/1 run: step" not in capsys.readouterr().out
