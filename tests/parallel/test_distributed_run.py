"""One simulation on several MPI ranks (fdem.parallel, docs/parallel.md): the particles of the
tiny sample split over 2 ranks (oversubscribed on this machine) against one process.

Every rank builds the whole model and advances its own particles; contact between particles of
two ranks is computed by both on ghost copies, each keeping the forces on its own nodes, and the
couples of every node are summed in the same order as in one process; the forces that several
ranks add to a shared object (the membrane nodes, a platen) are summed exactly. So the node
positions are bitwise those of one process, and only the sums over the ranks of their shares of
the energies differ, in the last bits."""

import json
from pathlib import Path

import numpy as np
import pytest

from fdem.errors import ConfigError
from fdem.parallel.partition import coordinate_bisection
from mpi_run import mpirun

SCRIPT = Path(__file__).with_name("tiny_sample_run.py")


def run_tiny(tmp_path, ranks: int, mode: str, steps: int) -> dict:
    out = tmp_path / f"{mode}-{ranks}.npz"
    p = mpirun(ranks, SCRIPT, out, mode, steps, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    d = np.load(out)
    return {k: d[k] for k in d.files}


@pytest.fixture(scope="module")
def pressed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("press")
    return run_tiny(tmp, 1, "press", 1500), run_tiny(tmp, 2, "press", 1500)


def test_coordinate_bisection_balances_the_weights_and_gives_the_same_parts_for_the_same_input():
    rng = np.random.default_rng(3)
    pts, w = rng.random((200, 3)) * [4.0, 1.0, 1.0], rng.random(200) + 0.5
    for n in (1, 2, 3, 4, 7):
        part = coordinate_bisection(pts, w, n)
        assert sorted(set(part)) == list(range(n))
        load = np.bincount(part, weights=w, minlength=n)
        assert load.max() / load.mean() < 1.05  # no part more than 5 % above the mean
        assert np.array_equal(part, coordinate_bisection(pts.copy(), w.copy(), n))
    # two parts of a long row: a cut across its longest side
    row = np.c_[np.arange(10.0), np.zeros(10), np.zeros(10)]
    assert coordinate_bisection(row, np.ones(10), 2).tolist() == [0] * 5 + [1] * 5


def test_coordinate_bisection_keeps_its_cut_axes_when_told_them():
    """A repartition of moved points (Run.rebalance) keeps the first split's cut axes: a sample
    stretched across its cuts keeps its parts; chosen afresh, the cuts turn with the longest side."""
    rng = np.random.default_rng(5)
    pts, w = rng.random((300, 3)) * [4.0, 2.0, 1.0], rng.random(300) + 0.5
    axes: dict = {}
    part = coordinate_bisection(pts, w, 4, axes)
    assert axes[(0, 4)] == 0 and len(axes) == 3  # the first cut across x, the longest side
    stretched = pts * [1.0, 5.0, 1.0]  # y is now the longest side
    assert np.array_equal(coordinate_bisection(stretched, w, 4, dict(axes)), part)
    assert np.mean(coordinate_bisection(stretched, w, 4) != part) > 0.3


@pytest.mark.parametrize("pts, w, n, what", [
    (np.zeros((1, 3)), np.ones(1), 2, "1 particles cannot be split over 2 ranks"),
    (np.zeros((3, 3)), np.ones(2), 2, "3 points but 2 weights"),
    (np.zeros((3, 3)), np.array([1.0, 0.0, 1.0]), 2, "weight must be positive"),
    (np.zeros((3, 3)), np.ones(3), 0, "must be >= 1"),
])
def test_coordinate_bisection_refuses_bad_input_with_one_message(pts, w, n, what):
    with pytest.raises(ConfigError, match=what):
        coordinate_bisection(pts, w, n)


def test_two_ranks_give_the_positions_of_one_process_bitwise_and_its_history_within_1e_10(pressed):
    one, two = pressed
    assert one["ghosts"][0] == 0 and two["ghosts"][0] > 0  # rank 0 reads nodes of rank 1 at every step
    assert set(two["owner"]) == {0, 1}
    keys = list(one["keys"])
    assert keys == list(two["keys"])
    h1, h2 = one["history"], two["history"]
    col = {k: i for i, k in enumerate(keys)}
    # the run exercises what crosses the ranks: contact, CIE damage and removals, the platens
    assert h1[-1, col["contact_touching"]] > 100 and h1[-1, col["broken_cie"]] >= 3 and h1[-1, col["Ed_J"]] > 0
    assert h1[:, col["platen_top_normal_force_N"]].max() > 0
    np.testing.assert_array_equal(two["x"], one["x"])
    for k in ("broken_cie", "contact_touching", "contact_pairs", "steps"):
        np.testing.assert_array_equal(h2[:, col[k]], h1[:, col[k]], err_msg=k)
    scale = np.maximum(np.abs(h1).max(axis=0), 1e-300)
    energy = np.abs(h1[:, col["W_J"]]).max() + np.abs(h1[:, col["Es_J"]]).max()
    scale[col["energy_residual"]] = 1.0  # already relative
    worst = (np.abs(h2 - h1) / scale).max(axis=0)
    assert worst.max() < 1e-10, dict(zip(keys, worst))
    assert energy > 0


def test_the_work_estimate_of_a_rebalance_counts_every_couple_once_on_any_rank_count(pressed):
    """The rebalance splits the particles by their estimated work per step
    (fdem.parallel.migration.work_weights): the bulk's tets, the CIEs, and the tet-tet couples by
    what their last update ran (listed, exact test, touching within a particle or between two), half to the particle of each
    element. In one process the totals are the counts times their costs; on 2 ranks, where a
    couple across the cut is computed by both ranks, each particle's work is still that of one
    process; and the rebalance takes the bisection of that work, not of the tets."""
    from fdem.physics import bulk, cohesive, contact

    one, two = pressed
    exact, pairs, touching, touching_inside = one["work_counts"]
    assert exact > touching > 100 and pairs > exact and 0 < touching_inside < touching  # the pressed sample: couples of every kind
    n_cells = one["held"][0, 1]
    np.testing.assert_allclose(one["work_bulk"].sum(), bulk.CELL_SECONDS * n_cells, rtol=1e-12)
    n_cie = one["history"][-1, list(one["keys"]).index("broken_cie")] / one["history"][-1, list(one["keys"]).index("broken_fraction")]
    np.testing.assert_allclose(one["work_cohesive"].sum(), cohesive.CIE_SECONDS * n_cie, rtol=1e-9)
    expected = (contact.PAIR_SECONDS * pairs + contact.EXACT_SECONDS * exact + contact.TOUCH_ONE_PARTICLE_SECONDS * touching_inside
                + contact.TOUCH_TWO_PARTICLES_SECONDS * (touching - touching_inside))
    np.testing.assert_allclose(one["work_contact"].sum(), expected, rtol=1e-12)
    np.testing.assert_allclose(one["work_total"], one["work_bulk"] + one["work_cohesive"] + one["work_contact"], rtol=1e-12)
    for k in ("work_bulk", "work_cohesive", "work_contact", "work_total"):
        np.testing.assert_allclose(two[k], one[k], rtol=1e-12, err_msg=k)
    # a couple across the cut runs its exact test on both ranks: never fewer than in one process
    # (here as many: none of them touches, and the separating axes the driver holds leave them out)
    assert two["work_counts"][0] >= exact
    np.testing.assert_array_equal(two["after_rebalance"], two["by_work"])
    assert np.any(two["by_work"] != two["by_tets"])  # the contact work moves the cut


def test_ranks_that_hold_only_their_own_particles_run_as_one_process_bitwise(tmp_path, pressed):
    """Each rank meshes and builds only its own particles (fdem.parallel.local_model: the split
    made before meshing; Sample.mesh(ids=...); build_breakable_model told the whole model's
    blocks), and its contact takes the other rank's elements near them as ghost copies at every
    search (contact::Driver::set_ghost_elements): the node positions are bitwise those of one
    process holding every particle, the broken CIEs and couples the same, the energies within
    1e-10 (their sums over the ranks)."""
    one, _ = pressed
    local = run_tiny(tmp_path, 2, "press-local", 1500)
    held = local["held"]  # (rank, (particles, cells)) of each rank's model
    assert held[:, 0].sum() == 19 and held[:, 1].sum() == one["held"][0, 1]  # each rank its own particles, nothing more
    np.testing.assert_array_equal(local["x"], one["x"])
    keys = list(one["keys"])
    assert keys == list(local["keys"])
    col = {k: i for i, k in enumerate(keys)}
    h1, h2 = one["history"], local["history"]
    for k in ("broken_cie", "contact_touching", "contact_pairs", "steps", "platen_top_normal_force_N"):
        np.testing.assert_array_equal(h2[:, col[k]], h1[:, col[k]], err_msg=k)
    scale = np.maximum(np.abs(h1).max(axis=0), 1e-300)
    scale[col["energy_residual"]] = 1.0
    worst = (np.abs(h2 - h1) / scale).max(axis=0)
    assert worst.max() < 1e-10, {k: w for k, w in zip(keys, worst) if w >= 1e-10}
    assert local["ghosts"][0] > 0 and local["ghosts"][1] > 0  # rank 0 reads ghost nodes of ghost elements
    assert "their migration is not done yet" in str(local["refused"])  # one message, not a wrong state


def test_three_ranks_holding_their_own_particles_take_ghosts_from_two_others_and_follow_one_process_bitwise(tmp_path, pressed):
    """Three ranks (oversubscribed): a rank's ghost elements come from two senders, appended in
    rank order, and its couples are still sorted by whole-model numbers as in one process."""
    one, _ = pressed
    three = run_tiny(tmp_path, 3, "press-local", 1500)
    held = three["held"]
    assert len(held) == 3 and held[:, 0].sum() == 19 and held[:, 1].sum() == one["held"][0, 1]
    np.testing.assert_array_equal(three["x"], one["x"])
    col = {k: i for i, k in enumerate(one["keys"])}
    for k in ("broken_cie", "contact_touching", "contact_pairs", "platen_top_normal_force_N"):
        np.testing.assert_array_equal(three["history"][:, col[k]], one["history"][:, col[k]], err_msg=k)


def test_ranks_that_hold_only_their_own_particles_with_ten_node_tets_run_as_one_process_bitwise(tmp_path):
    """The same with ten-node tets, whose contact elements are their 8 sub-tets (the ghost
    elements too): node positions bitwise, couples listed and touching equal."""
    one, local = run_tiny(tmp_path, 1, "press-p2", 1000), run_tiny(tmp_path, 2, "press-local-p2", 1000)
    assert local["held"][:, 1].sum() == one["held"][0, 1] and local["ghosts"][1] > 0
    np.testing.assert_array_equal(local["x"], one["x"])
    col = {k: i for i, k in enumerate(one["keys"])}
    for k in ("contact_touching", "contact_pairs", "broken_cie"):
        np.testing.assert_array_equal(local["history"][:, col[k]], one["history"][:, col[k]], err_msg=k)
    assert one["history"][-1, col["contact_touching"]] > 1000


def test_ranks_holding_some_particles_estimate_the_time_step_of_one_process_bitwise(tmp_path):
    """Only particles 1, 11 and 12 breakable (the others merged: continuous inside; one rank's
    model holds none of the three, so it has no CIE) and time.dt = 0: the Lanczos estimate runs
    over the ranks (each its own dofs, correctly rounded dot products, the bounds' max over the
    ranks) and gives the one process's step to the bit; the node positions follow bitwise."""
    one, local = run_tiny(tmp_path, 1, "press-some", 700), run_tiny(tmp_path, 2, "press-local-some", 700)
    assert one["dt"][0] == local["dt"][0] and one["omega2"][0] == local["omega2"][0]
    assert 1e-9 < one["dt"][0] < 1e-7
    np.testing.assert_array_equal(local["x"], one["x"])
    col = {k: i for i, k in enumerate(one["keys"])}
    for k in ("contact_touching", "contact_pairs", "broken_cie"):
        np.testing.assert_array_equal(local["history"][:, col[k]], one["history"][:, col[k]], err_msg=k)
    assert one["history"][-1, col["contact_touching"]] > 100


def test_contact_forces_across_the_rank_boundary_are_equal_and_opposite(tmp_path):
    """No platens, no gravity: whatever the particles of the two ranks do to each other (here
    they collide and break), the total momentum stays zero to round-off."""
    two = run_tiny(tmp_path, 2, "collide", 800)
    keys = list(two["keys"])
    h = two["history"]
    assert two["ghosts"][0] > 0 and h[-1, keys.index("contact_touching")] > 100 and h[-1, keys.index("broken_cie")] > 0
    p = two["momentum"]  # [row] (P_x, P_y, P_z, sum of m |v|) summed over the ranks
    assert p[0, 3] > 0.1
    assert np.abs(p[:, :3]).max() < 1e-13 * p[:, 3].min()


def test_node_sets_on_particles_of_both_ranks_give_the_reactions_and_displacements_of_one_process(tmp_path):
    """[boundary] sets on particles (the bisection along the sample's axis puts the bottom set on
    rank 0's particles, the top set on rank 1's): each rank prescribes its own share, and the
    sets' reaction and displacement columns are summed over the ranks."""
    one, two = run_tiny(tmp_path, 1, "sets", 900), run_tiny(tmp_path, 2, "sets", 900)
    keys = list(one["keys"])
    col = {k: i for i, k in enumerate(keys)}
    h1, h2 = one["history"], two["history"]
    assert len(set(two["owner"].tolist())) == 2
    np.testing.assert_array_equal(two["x"], one["x"])
    assert h1[-1, col["disp_top_z_m"]] == pytest.approx(-3.0 * 900 * 1.5e-8, rel=1e-9) and h1[-1, col["disp_bottom_z_m"]] == 0.0
    assert h1[-1, col["force_top_z_N"]] > 100.0  # the grains push back on the top set
    for k in ("force_top_z_N", "force_bottom_z_N", "force_top_x_N", "disp_top_z_m", "disp_bottom_z_m"):
        np.testing.assert_allclose(h2[:, col[k]], h1[:, col[k]], rtol=1e-12, atol=1e-12 * np.abs(h1[:, col[k]]).max(), err_msg=k)


def test_a_single_particle_cannot_be_split_over_two_ranks(tmp_path):
    p = mpirun(2, "-m", "fdem", "contact", "--set", "mesh.h=0.02", "--set", "time.duration=1e-6", "--out", tmp_path / "out",
               cwd=tmp_path)
    assert p.returncode != 0
    assert "1 particles cannot be split over 2 ranks" in p.stdout + p.stderr
    assert not (tmp_path / "out" / "summary.json").exists()


def test_bad_input_under_mpirun_gives_one_message_not_one_per_rank(tmp_path):
    """Bad input found before the run is the same on every rank: rank 0 says it, once."""
    sample = Path(__file__).resolve().parents[1] / "data" / "tiny_sample"
    p = mpirun(2, "-m", "fdem", "triaxial", "--sample", sample, "--set", "triaxial.pressure=-1", "--out", tmp_path / "out",
               cwd=tmp_path)
    assert p.returncode == 2
    err = p.stdout + p.stderr
    assert err.count("fdem: error:") == 1 and "pressure" in err and "Traceback" not in err
    assert not (tmp_path / "out" / "summary.json").exists()


def test_particles_that_migrate_to_the_other_rank_continue_as_in_one_process_bitwise(tmp_path):
    """The press of the tiny sample; every 500 steps every particle moves to the other rank with
    its state (Run.migrate: node positions and velocities, CIE damage and energies, friction
    springs of its contact couples). A migration makes the contact search anew; the one process
    searches at the same steps (Term.resplit), and the two runs stay the same to the bit; also
    when the ranks name the nodes and elements they exchange (ghost nodes, the nodes sent at a
    search, the couple records) by other numbers than their model's, as models of some of the
    particles will (contact::Driver::set_global_numbers)."""
    one, two = run_tiny(tmp_path, 1, "migrate", 1500), run_tiny(tmp_path, 2, "migrate", 1500)
    renumbered = run_tiny(tmp_path, 2, "migrate-renumbered", 1500)
    np.testing.assert_array_equal(renumbered["x"], one["x"])
    np.testing.assert_array_equal(renumbered["history"], two["history"])
    assert int(two["migrations"][0]) == 3 and int(one["migrations"][0]) == 0
    owners = two["owners"]
    assert np.all(owners[1:] != owners[:-1])  # every particle changed rank at every migration
    keys = list(one["keys"])
    col = {k: i for i, k in enumerate(keys)}
    h1, h2 = one["history"], two["history"]
    assert h1[-1, col["broken_cie"]] >= 3 and h1[-1, col["contact_touching"]] > 100 and h1[-1, col["Ef_contact_J"]] > 0
    np.testing.assert_array_equal(two["x"], one["x"])
    for k in ("broken_cie", "contact_touching", "contact_pairs", "platen_top_normal_force_N"):
        np.testing.assert_array_equal(h2[:, col[k]], h1[:, col[k]], err_msg=k)
    scale = np.maximum(np.abs(h1).max(axis=0), 1e-300)
    scale[col["energy_residual"]] = 1.0
    worst = (np.abs(h2 - h1) / scale).max(axis=0)
    assert worst.max() < 1e-10, {k: w for k, w in zip(keys, worst) if w >= 1e-10}  # the energies' sums: their order


def test_a_checkpoint_after_a_migration_restores_the_split_it_was_written_on(tmp_path):
    """Written after every particle moved to the other rank; the restoring run is built with
    the first split and takes the checkpoint's (its archives are of that split)."""
    d = run_tiny(tmp_path, 2, "restart-migrated", 400)
    assert np.all(d["owner_a"] == d["owner_b"])
    assert d["broken"][0] == d["broken"][1]
    np.testing.assert_array_equal(d["xb"], d["xa"])
    np.testing.assert_array_equal(d["eb"], d["ea"])


def test_a_checkpoint_of_two_ranks_restarts_on_two_ranks_bitwise(tmp_path):
    """Each rank writes its own archive into the one file (h5py's MPI build, a Debian package of
    debian-packages.txt) and reads back only its own."""
    d = run_tiny(tmp_path, 2, "restart", 600)
    assert bool(d["h5py_mpi"]), "h5py without MPI under mpirun: install python3-h5py-mpi (debian-packages.txt)"
    assert str(d["io"]) == "mpio"
    assert d["read"].tolist() == [True, False]  # rank 0 read its archive only
    assert d["broken"][0] > 0 and d["broken"][0] == d["broken"][1]
    np.testing.assert_array_equal(d["xb"], d["xa"])
    np.testing.assert_array_equal(d["eb"], d["ea"])


TRIAXIAL = Path(__file__).with_name("tiny_triaxial_run.py")


def history(folder: Path) -> tuple[list, np.ndarray]:
    lines = (folder / "history.csv").read_text().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def same_triaxial_histories(a: Path, b: Path, rel: float) -> tuple[dict, np.ndarray]:
    """Asserts that two triaxial runs' histories agree: the sums over the ranks of their shares
    (energies, broken area) within `rel` of each column's largest value, since they are added in
    another order; everything else -- stresses, strains, volumes, platen and membrane forces,
    counts -- to the bit (the forces on shared objects are summed exactly: core/exact_sum.hpp).
    Returns (column index by name, a's history)."""
    k1, h1 = history(a)
    k2, h2 = history(b)
    assert k1 == k2 and h1.shape == h2.shape
    col = {k: i for i, k in enumerate(k1)}
    sums = {k for k in k1 if k.endswith("_J") or k in ("energy_residual", "Ek_over_W", "broken_area_m2")}
    for k in k1:
        if k not in sums:
            np.testing.assert_array_equal(h2[:, col[k]], h1[:, col[k]], err_msg=k)
    scale = np.maximum(np.abs(h1).max(axis=0), 1e-300)
    scale[col["energy_residual"]] = 1.0  # already relative to the work
    worst = (np.abs(h2 - h1) / scale).max(axis=0)
    assert worst.max() < rel, {k: w for k, w in zip(k1, worst) if w >= rel}
    return col, h1


WEAK = ["cohesive.ft_mean=1e6", "cohesive.GIc=1", "cohesive.GIIc=5", "run.migrate_every=1500"]


@pytest.fixture(scope="module")
def triaxial_runs(tmp_path_factory):
    """The short triaxial test of the tiny sample with weak grains on 1 and on 2 ranks, every
    particle moving to the other rank every 1,500 steps: the run folders tx1, tx2."""
    tmp = tmp_path_factory.mktemp("triaxial")
    for n in (1, 2):
        p = mpirun(n, TRIAXIAL, tmp / f"tx{n}", "--next-rank", *WEAK, cwd=tmp)
        assert p.returncode == 0, p.stdout + p.stderr
    return tmp


def test_the_triaxial_test_on_two_ranks_gives_the_positions_and_stresses_of_one_process_bitwise(triaxial_runs):
    """The membrane, the pressure on it and the servo platens are every rank's; the particles and
    their contact with the membrane are split. Consolidation, then shearing to 0.2 %, with weak
    grains: CIEs break and their faces join the surface the membrane touches. Every 1,500 steps
    every particle migrates to the other rank (Run.migrate: its nodes, CIE damage, contact and
    membrane-contact springs); the one process searches at those steps too (Term.resplit)."""
    tmp_path = triaxial_runs
    col, h1 = same_triaxial_histories(tmp_path / "tx1", tmp_path / "tx2", 1e-12)
    assert h1[-1, col["stage"]] == 1 and h1[-1, col["eps_a"]] >= 0.002  # consolidated and sheared
    assert h1[-1, col["membrane_contact_touching"]] > 0 and h1[-1, col["contact_touching"]] > 0
    assert h1[-1, col["broken_cie"]] > 50
    for f in sorted((tmp_path / "tx1" / "snapshots").glob("*.npz")):  # the whole model's node positions
        a, b = np.load(f), np.load(tmp_path / "tx2" / "snapshots" / f.name)
        np.testing.assert_array_equal(b["x"], a["x"])
        np.testing.assert_array_equal(b["broken"], a["broken"])
    s1 = json.loads((tmp_path / "tx1" / "summary.json").read_text())
    s2 = json.loads((tmp_path / "tx2" / "summary.json").read_text())
    assert s2["ranks"] == 2 and s1["ranks"] == 1
    assert s2["migrations"] >= 2 and s1["migrations"] == 0
    assert s2["q_peak_Pa"] == pytest.approx(s1["q_peak_Pa"], rel=1e-10)
    assert s2["fragment_volumes_m3"] == pytest.approx(s1["fragment_volumes_m3"], rel=1e-12)
    assert (tmp_path / "tx2" / "stress_strain.png").is_file() and (tmp_path / "tx2" / "membrane.pvd").is_file()


def test_a_triaxial_test_on_two_ranks_killed_in_the_shearing_and_resumed_writes_the_same_history(triaxial_runs, tmp_path):
    """The run the demo triaxial makes on 2 ranks: CIEs break on both ranks (their fracture
    faces join the surface the membrane touches), the particles migrate, the run is killed in
    the shearing and resumed from its checkpoint; its history equals the uninterrupted one's
    byte for byte, and so does its summary's migration count."""
    whole = triaxial_runs / "tx2"
    p = mpirun(2, TRIAXIAL, tmp_path / "killed", "--next-rank", "--kill-at", "0.001", *WEAK, cwd=tmp_path)
    assert p.returncode != 0 and not (tmp_path / "killed" / "history.csv").exists()
    assert (tmp_path / "killed" / "history.csv.partial").read_text().count("\n") > 3
    p = mpirun(2, TRIAXIAL, tmp_path / "killed", "--next-rank", "--resume", *WEAK, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "killed" / "history.csv").read_text() == (whole / "history.csv").read_text()
    k, h = history(whole)
    col = {c: i for i, c in enumerate(k)}
    assert h[-1, col["broken_cie"]] > 50 and h[-1, col["stage"]] == 1
    s1 = json.loads((whole / "summary.json").read_text())
    s2 = json.loads((tmp_path / "killed" / "summary.json").read_text())
    assert s1["migrations"] >= 1 and s2["migrations"] == s1["migrations"]


LOCAL = ["cohesive.ft_mean=1e6", "cohesive.GIc=1", "cohesive.GIIc=5", "run.migrate_every=0", 'run.rank_model="own"']


@pytest.fixture(scope="module")
def local_triaxial_runs(tmp_path_factory):
    """The short triaxial test with weak grains in one process and on 2 ranks that each mesh
    and hold only their own particles (run.rank_model = "own"; one process holds them all
    whatever run.rank_model): the run folders tx1, tx2."""
    tmp = tmp_path_factory.mktemp("local_triaxial")
    for n in (1, 2):
        p = mpirun(n, TRIAXIAL, tmp / f"tx{n}", *LOCAL, cwd=tmp)
        assert p.returncode == 0, p.stdout + p.stderr
    return tmp


def test_a_triaxial_test_on_ranks_holding_only_their_own_particles_follows_one_process_bitwise(local_triaxial_runs):
    """The membrane, its pressure and the platens on every rank; each rank's model its own
    particles only, numbered as the whole model by global numbers; the other rank's contact
    elements near them come as ghost copies at every search (contact::Driver::set_ghost_elements).
    Consolidation and shearing to 0.2 % with over a hundred CIEs broken: the node positions and
    broken CIEs at the snapshots are bitwise those of one process, so are the stresses, strains
    and counts of every history row; the sums over the ranks (energies) within 1e-10; the
    figures, fragment volumes and ParaView frames come from the whole model gathered
    (fdem.parallel.whole_model, Partition.gather_cells), the frames byte for byte those of one
    process."""
    tmp = local_triaxial_runs
    col, h1 = same_triaxial_histories(tmp / "tx1", tmp / "tx2", 1e-10)
    assert h1[-1, col["stage"]] == 1 and h1[-1, col["eps_a"]] >= 0.002 and h1[-1, col["broken_cie"]] > 100
    assert h1[-1, col["membrane_contact_touching"]] > 0
    snaps = sorted((tmp / "tx1" / "snapshots").glob("*.npz"))
    assert len(snaps) == 2
    for f in snaps:
        a, b = np.load(f), np.load(tmp / "tx2" / "snapshots" / f.name)
        np.testing.assert_array_equal(b["x"], a["x"])
        np.testing.assert_array_equal(b["broken"], a["broken"])
    s1 = json.loads((tmp / "tx1" / "summary.json").read_text())
    s2 = json.loads((tmp / "tx2" / "summary.json").read_text())
    assert s1["particles_held_per_rank"] == [19] and s1["rank_model"] == "whole" and s2["rank_model"] == "own"
    held = s2["particles_held_per_rank"]
    assert len(held) == 2 and min(held) > 0 and sum(held) == 19, held  # each its own particles, no halo
    assert sum(s2["cells_held_per_rank"]) == s1["cells_held_per_rank"][0]
    for k in ("n_cells", "n_nodes", "n_particles"):  # the whole model's, not rank 0's
        assert s2[k] == s1[k], k
    assert s2["q_peak_Pa"] == s1["q_peak_Pa"] and s2["shear_band"] == s1["shear_band"]
    assert s2["fragment_volumes_m3"] == s1["fragment_volumes_m3"] and len(s1["fragment_volumes_m3"]) > 19
    assert s2["added_mass_fraction"] == pytest.approx(s1["added_mass_fraction"], rel=1e-12) and s1["added_mass_fraction"] > 0
    for name in ("stress_strain.png", "breakage.png", "deformation.png", "cut_plane.png"):
        assert (tmp / "tx2" / name).is_file(), name
    # ParaView (the whole mesh, its damage and fragments; the membrane) byte for byte
    same_files(tmp / "tx1", tmp / "tx2", ["fields.pvd", "membrane.pvd", "fields/*.vtu", "membrane/*.vtu"])


def same_files(a: Path, b: Path, patterns: list[str]) -> None:
    for pattern in patterns:
        names = sorted(f.relative_to(a) for f in a.glob(pattern))
        assert names and names == sorted(f.relative_to(b) for f in b.glob(pattern)), pattern
        for n in names:
            assert (b / n).read_bytes() == (a / n).read_bytes(), n


def test_a_triaxial_test_on_ranks_holding_some_particles_killed_and_resumed_writes_the_same_history(local_triaxial_runs, tmp_path):
    """Each rank restores its own model's archive (the same split: the sample's, made before
    meshing): the resumed run's history equals the uninterrupted one's byte for byte."""
    whole = local_triaxial_runs / "tx2"
    p = mpirun(2, TRIAXIAL, tmp_path / "killed", "--kill-at", "0.001", *LOCAL, cwd=tmp_path)
    assert p.returncode != 0 and not (tmp_path / "killed" / "history.csv").exists()
    p = mpirun(2, TRIAXIAL, tmp_path / "killed", "--resume", *LOCAL, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "killed" / "history.csv").read_text() == (whole / "history.csv").read_text()
    same_files(whole, tmp_path / "killed", ["fields.pvd", "fields/*.vtu"])
    for f in sorted((whole / "snapshots").glob("*.npz")):
        a, r = np.load(f), np.load(tmp_path / "killed" / "snapshots" / f.name)
        np.testing.assert_array_equal(r["x"], a["x"])


def test_a_packing_on_two_ranks_places_every_particle_as_one_process_does(tmp_path):
    """`fdem sample`'s short packing (tests/experiments/test_sample.py): the cylinder wall and the
    platens against the particles of two ranks, which are split anew every 400 steps (the wall
    rebuilt on each rank's surface; the one process searches at those steps too)."""
    for n in (1, 2):
        p = mpirun(n, Path(__file__).with_name("sample_run.py"), tmp_path / f"s{n}", "run.migrate_every=400", cwd=tmp_path)
        assert p.returncode == 0, p.stdout + p.stderr
    a, b = (json.loads((tmp_path / f"s{n}" / "sample.json").read_text()) for n in (1, 2))
    assert a["particles"] == b["particles"]  # the hulls and their placements, every float to the last bit
    assert a["void_ratio"] == b["void_ratio"] and a["height_m"] == b["height_m"]
    assert a["packing"]["largest_rigid_misfit_m"] == b["packing"]["largest_rigid_misfit_m"]
    s2 = json.loads((tmp_path / "s2" / "summary.json").read_text())
    assert s2["ranks"] == 2 and s2["steps"] == json.loads((tmp_path / "s1" / "summary.json").read_text())["steps"]
    assert s2["migrations"] >= s2["steps"] // 400 - 2 > 10
    assert max(st["wall_pressure_Pa"] for st in b["packing"].values() if isinstance(st, dict) and "wall_pressure_Pa" in st) > 0
