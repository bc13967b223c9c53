"""`fdem triaxial-plot RUN` (fdem.tools.triaxial_plot): the figures and analysis of a triaxial run
so far, from its history file, on a synthetic history with known answers."""

import numpy as np
import pytest

from fdem import cli
from fdem.tools import triaxial_plot

E, SIGMA3, EPS_PEAK = 2.0e9, 8.0e5, 0.02
HEADER = ["steps", "time_s", "stage", "eps_a", "eps_v", "q_Pa", "sigma_3_Pa", "W_J", "Es_J", "Ek_J", "Ef_J", "Ed_J",
          "Edamp_J", "energy_residual", "broken_cie", "broken_fraction"]


def history(n_shear: int, eps_max: float = 0.05) -> list[list[float]]:
    """10 consolidation rows, then n_shear rows of shearing: q = E eps_a up to 2 MPa, then a
    parabola peaking at EPS_PEAK; compaction, then dilation; CIEs breaking (of 4,000)."""
    rows = [[100 * k, 1e-5 * k, 0, 0, 0, 1e3, SIGMA3, 1.0, 0.5, 0.1, 0.4, 0, 0, 1e-5, 0, 0] for k in range(10)]
    for k, ea in enumerate(np.linspace(0, eps_max, n_shear)):
        q = min(E * ea, 2.0e6 + 1.0e6 * (1 - ((ea - EPS_PEAK) / EPS_PEAK) ** 2))
        ev = 0.5 * ea - 12.0 * ea ** 2
        broken = int(4000 * 0.05 * ea / eps_max)
        w = 1.0 + 400 * ea
        rows.append([1000 + 100 * k, 1e-4 + 1e-5 * k, 1, ea, ev, q, SIGMA3, w, 0.5 + 40 * ea, 0.1, 0.4 + 300 * ea,
                     60 * ea, 0, -2e-4, broken, broken / 4000])
    return rows


def write_run(folder, rows, name="history.csv.partial", cut_last=False):
    folder.mkdir()
    text = ",".join(HEADER) + "\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    if cut_last:
        text = text[: text.rstrip("\n").rfind(",")]  # the run was writing its last row
    (folder / name).write_text(text)
    (folder / "config.toml").write_text(f"[triaxial]\npressure = {SIGMA3}\n")


def test_the_figures_and_the_analysis_of_a_run_so_far(tmp_path, capsys):
    run = tmp_path / "run"
    write_run(run, history(201), cut_last=True)
    assert cli.main(["triaxial-plot", str(run)]) == 0
    out = capsys.readouterr().out
    for f in ("stress_strain.png", "breakage.png", "energy_increments.png"):
        assert (run / "so-far" / f).stat().st_size > 10_000
    r = triaxial_plot.plot_so_far(run)
    assert r["shear_rows"] == 200 and r["rows"] == 210  # the cut last row left out
    assert r["n_cie"] == 4000
    assert r["q_max_row_Pa"] == pytest.approx(3.0e6, rel=1e-3) and r["eps_a_at_q_max_row"] == pytest.approx(EPS_PEAK, abs=3e-4)
    assert r["q_peak_Pa"] == pytest.approx(3.0e6, rel=0.02) and r["eps_a_peak"] == pytest.approx(EPS_PEAK, abs=2e-3)
    assert r["E_i_Pa"] == pytest.approx(E, rel=0.02)
    # phi_p from sin phi = q / (q + 2 sigma_3) at the peak
    assert r["phi_p_deg"] == pytest.approx(np.degrees(np.arcsin(3.0e6 / (3.0e6 + 2 * SIGMA3))), abs=0.5)
    assert "q_peak = 3" in out and "so-far" in out


def test_a_finished_run_is_read_from_its_history_csv(tmp_path):
    run = tmp_path / "run"
    write_run(run, history(50), name="history.csv")
    r = triaxial_plot.plot_so_far(run)
    assert r["history"] == "history.csv" and r["shear_rows"] == 50


@pytest.mark.parametrize("case, message", [
    ("missing", "is not a folder"),
    ("empty", "no history.csv or history.csv.partial"),
    ("consolidating", "rows of shearing so far, at least 5 needed"),
    ("other", "is not the history of a triaxial test"),
])
def test_bad_run_folders_give_one_clear_error(tmp_path, capsys, case, message):
    run = tmp_path / "run"
    if case == "empty":
        run.mkdir()
    elif case == "consolidating":
        write_run(run, history(3))
    elif case == "other":
        run.mkdir()
        (run / "history.csv.partial").write_text("steps,W_J\n1,2\n")
    assert cli.main(["triaxial-plot", str(run)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (run / "so-far").exists()
