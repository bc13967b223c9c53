"""`fdem sample` end to end (fdem.experiments.sample): the tiny preset reaches its target void
ratio within 1 %, no two particles overlap and none crosses the wall or the platens (exact
predicates); the same seed gives the same sample.json bit for bit on one and on two threads (a
short packing: each stage bounded in time); bad input is one clear error, exit 2, and no
sample.json."""
import json

import numpy as np
import pytest

from fdem import cli, config
from fdem.experiments import sample as sample_exp
from fdem.geometry import polyhedra
from fdem.samples import sample as sample_mod

TINY = ["sample.preset=\"tiny\"", "sample.mesh_h=0"]
SHORT = TINY + ["packing.max_time=0.01"]  # every stage ends at its time bound: a short, complete run


def make(folder, sets, threads):
    cfg = config.load(sample_exp.SCHEMA, None, sets + [f"run.threads={threads}"], 0)
    return sample_exp.make_sample(cfg, folder, progress=False, log=lambda *a: None)


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    base = tmp_path_factory.mktemp("short")
    return {t: (base / f"t{t}", make(base / f"t{t}", SHORT, t)) for t in (1, 2)}


# about 56,000 steps, under a minute on 2 cores: settle, compact to the target height, rest
def test_tiny_preset_reaches_its_target_void_ratio_without_overlaps(tmp_path):
    folder = tmp_path / "tiny"
    summary = make(folder, TINY, 2)
    # both ways to the target height count: compacted to it, or settled just below it (the
    # platen is put there); which one a run takes follows small changes of the step
    reached = ("target void ratio reached", "settled below the target height: the top platen was put at it")
    assert summary["outcome"] in reached
    assert [st["reason"] for st in summary["stages"].values()] == ["settled", summary["outcome"], "at rest"]
    assert summary["stages"]["rest"]["top_stress_Pa"] < 2 * 200.0  # unjammed: no unloading needed
    # the top platen stops at the target height exactly (Platens.move_to), the rest keeps it there
    assert summary["stages"]["compact"]["void_ratio"] == pytest.approx(summary["target_void_ratio"], rel=1e-12)
    assert summary["void_ratio_packed"] == pytest.approx(summary["target_void_ratio"], rel=1e-12)
    assert summary["void_ratio"] == pytest.approx(summary["target_void_ratio"], rel=0.01)
    s = sample_mod.load(folder)
    assert len(s) == summary["n_particles"] >= 10
    assert s.void_ratio == pytest.approx(summary["void_ratio"], rel=1e-12)
    placed = [s.placed(i) for i in range(len(s))]
    for i in range(len(placed)):  # exact: separating axes of the convex hulls
        assert polyhedra.inside_cylinder(placed[i], s.radius)
        assert placed[i].vertices[:, 2].min() >= 0.0 and placed[i].vertices[:, 2].max() <= s.height
        for j in range(i):
            assert not polyhedra.overlaps(placed[i], placed[j], 0.0)
    assert summary["largest_overlap_m"] == 0.0
    assert summary["largest_rigid_misfit_m"] < 1e-3 * summary["contact_buffer_m"]  # the packing mesh moved rigidly
    assert summary["largest_shrink"] < 0.01
    assert abs(summary["energy_residual_max"]) < 1e-3
    for name in ("psd.png", "sample.png", "history.csv", "summary.json", "config.toml"):
        assert (folder / name).is_file()


def test_same_seed_same_sample_json_on_one_and_two_threads(short):
    (f1, s1), (f2, _) = short[1], short[2]
    assert all(st["reason"] == "time bound" for st in s1["stages"].values())
    a, b = json.loads((f1 / "sample.json").read_text()), json.loads((f2 / "sample.json").read_text())
    assert a["config"]["run"]["threads"] == 1 and b["config"]["run"]["threads"] == 2
    a["config"]["run"]["threads"] = b["config"]["run"]["threads"] = 0
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # every float to the last bit
    h1 = np.loadtxt(f1 / "history.csv", delimiter=",", skiprows=1)
    h2 = np.loadtxt(f2 / "history.csv", delimiter=",", skiprows=1)
    assert np.array_equal(h1, h2)


@pytest.mark.parametrize("setting, message", [
    ("sample.d_min=0.03", "d_min"),
    ("sample.d50=0.005", "d50"),
    ("sample.uniformity=0", "uniformity"),
    ("sample.diameter=0.02", "wider than the largest particle"),
    ("sample.n_vertices=3", "n_vertices"),
    ("sample.mesh_h=0.01", "smaller than the smallest particle"),
    ("sample.void_ratio=0.2", "cannot be reached"),
    ("sample.void_ratio=-1", "void_ratio"),
])
def test_bad_input_is_one_clear_error_and_no_sample(tmp_path, capsys, setting, message):
    out = tmp_path / "s"
    assert cli.main(["sample", "--preset", "tiny", "--set", setting, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not (out / "sample.json").exists() and not (out / "summary.json").exists()
