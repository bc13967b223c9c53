"""Bad input: one clear error each, non-zero exit code, no result files that look complete."""

import pytest

from fdem import cli
from fdem import config
from fdem.experiments.explicit_run import ELASTIC

FAST = ["--set", "mesh.h=0.03", "--set", "mesh.order=1", "--set", "time.duration=1e-5", "--no-progress"]


def run_cli(tmp_path, *args):
    out = tmp_path / "out"
    code = cli.main(["elastic", *FAST, *args, "--out", str(out)])  # later --set wins
    return code, out


@pytest.mark.parametrize("setting, message", [
    ("material.Ee=1e9", "unknown config key 'material.Ee'"),
    ("materail.E=1e9", "unknown config key 'materail'"),
    ("material.E=-1e9", "material.E must be positive"),
    ("material.E=0", "material.E must be positive"),
    ("material.rho=0", "material.rho must be positive"),
    ("material.nu=0.5", "material.nu must lie in (-1, 0.5)"),
    ("material.nu=-1.0", "material.nu must lie in (-1, 0.5)"),
    ("material.E=inf", "material.E must be positive and finite"),
    ("material.E=nan", "material.E must be a finite number"),
    ("mesh.h=-0.01", "mesh.h must be positive"),
    ("mesh.order=3", "mesh.order must be 1 or 2"),
    ("material.law=rubber", "material.law must be"),
    ("loading.gravity=[0,0,nan]", "loading.gravity"),
    ("boundary.top.select=middle", "boundary.top.select must be one of"),
    ("time.dt=-1e-7", "time.dt must be >= 0"),
    ('run.rank_model="own"', 'elastic: run.rank_model = "own" (ranks that each hold their own particles) is for fdem triaxial only'),
    ('run.rank_model="halo"', "run.rank_model must be 'whole' or 'own', got 'halo'"),
])
def test_bad_setting_gives_one_clear_error(tmp_path, capsys, setting, message):
    code, out = run_cli(tmp_path, "--set", setting)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert err.count("error") == 1
    assert not (out / "summary.json").exists() and not (out / "history.csv").exists()


def test_unknown_key_in_toml_file(tmp_path, capsys):
    f = tmp_path / "run.toml"
    f.write_text("[material]\nE = 1e9\nyoung = 2\n")
    code, _ = run_cli(tmp_path, str(f))
    assert code == 2 and "unknown config key 'material.young'" in capsys.readouterr().err


def test_missing_config_file(tmp_path, capsys):
    code, _ = run_cli(tmp_path, str(tmp_path / "nope.toml"))
    assert code == 2 and "config file not found" in capsys.readouterr().err


def test_values_survive_a_round_trip_through_the_resolved_config(tmp_path):
    cfg = config.load(ELASTIC, overrides=["material.E=7e10", "boundary.side.select=\"x_min\""])
    f = tmp_path / "resolved.toml"
    f.write_text(config.dumps(cfg))
    assert config.load(ELASTIC, f) == cfg


def _write_single_tet_msh(path, inverted, flat=False):
    """A one-tet gmsh 4.1 ASCII file; inverted swaps two vertices (negative orientation),
    flat puts the fourth vertex in the plane of the other three (a degenerate cell)."""
    tet = "1 1 3 2 4" if inverted else "1 1 2 3 4"
    top = "0.3 0.3 0" if flat else "0 0 1"
    path.write_text(
        "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n"
        "$PhysicalNames\n1\n3 1 \"particle\"\n$EndPhysicalNames\n"
        "$Entities\n0 0 0 1\n1 0 0 0 1 1 1 1 1 0\n$EndEntities\n"
        f"$Nodes\n1 4 1 4\n3 1 0 4\n1\n2\n3\n4\n0 0 0\n1 0 0\n0 1 0\n{top}\n$EndNodes\n"
        f"$Elements\n1 1 1 1\n3 1 4 1\n{tet}\n$EndElements\n")


def test_inverted_cell_in_a_user_mesh_is_refused(tmp_path, capsys):
    good, bad = tmp_path / "good.msh", tmp_path / "bad.msh"
    _write_single_tet_msh(good, inverted=False)
    _write_single_tet_msh(bad, inverted=True)
    common = ["--set", "mesh.shape=file", "--set", "mesh.order=1", "--set", "time.duration=1e-6",
              "--set", "output.field_interval=-1", "--set", "boundary.top.depth=0.1", "--set", "boundary.bottom.depth=0.1",
              "--no-progress"]
    assert cli.main(["elastic", "--set", f"mesh.file=\"{good}\"", *common, "--out", str(tmp_path / "g")]) == 0
    code = cli.main(["elastic", "--set", f"mesh.file=\"{bad}\"", *common, "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2 and "inverted" in err
    assert not (tmp_path / "b" / "summary.json").exists()


def test_degenerate_cell_in_a_user_mesh_is_refused(tmp_path, capsys):
    flat = tmp_path / "flat.msh"
    _write_single_tet_msh(flat, inverted=False, flat=True)
    code = cli.main(["elastic", "--set", f"mesh.file=\"{flat}\"", "--set", "mesh.shape=file", "--set", "mesh.order=1",
                     "--set", "time.duration=1e-6", "--no-progress", "--out", str(tmp_path / "f")])
    err = capsys.readouterr().err
    assert code == 2 and ("degenerate" in err or "inverted" in err)
    assert not (tmp_path / "f" / "summary.json").exists()


def test_missing_mesh_file(tmp_path, capsys):
    code, out = run_cli(tmp_path, "--set", "mesh.shape=file", "--set", f"mesh.file=\"{tmp_path / 'none.msh'}\"")
    assert code == 2 and "none.msh" in capsys.readouterr().err


@pytest.mark.parametrize("command", cli.commands_with_out())
def test_out_that_is_an_existing_file_gives_one_clear_error(tmp_path, capsys, command):
    target = tmp_path / "taken"
    target.write_text("not a folder\n")
    assert cli.main([command, "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exists and is not a folder" in err and "Traceback" not in err
    assert target.read_text() == "not a folder\n"  # left as it was
    nested = target / "run"  # a file on the way
    assert cli.main([command, "--out", str(nested)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot create the output folder" in err and "Traceback" not in err
