"""Results of a triaxial test (fdem.experiments.triaxial): the summary from the shearing
history (fdem.analysis.triaxial) and the figures of the paper's Sect. 5.1 and 5.4.

stress_strain.png       q and eps_v against eps_a (Fig. 10)
breakage.png            CIEs broken per 0.4 % of eps_a, their accumulated fraction, q (Fig. 14)
energy_increments.png   energy terms per 0.08 % of eps_a (Fig. 20) and accumulated (Fig. 21)
deformation.png         the sample's surface coloured by displacement at the snapshot strains (Fig. 7)
cut_plane.png           the section y = 0: displacement and broken CIEs (Fig. 8), their density (Fig. 9)
membrane/               the membrane at the snapshot strains (ParaView, membrane.pvd)

Plots show mm, MPa and %; arguments are SI. Matplotlib on the Agg backend.
"""

from __future__ import annotations

import math
import os

import numpy as np

from fdem.analysis import triaxial as tx
from fdem.errors import ConfigError
from fdem.run import output


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def shear_rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["stage"] == 1]


def finalize(test, run, folder, summary: dict) -> None:
    rows = run.rows
    sh = shear_rows(rows)
    st = test.state
    cons = st.get("consolidated") or {}
    summary.update({"breakable": test.breakable, "pressure_Pa": test.cfg["triaxial"]["pressure"],
                    "sample": str(test.cfg["triaxial"]["sample"]), "sample_particles": len(test.sample),
                    "sample_void_ratio": test.sample.void_ratio, "membrane_radius_m": test.radius,
                    "void_ratio_consolidated": cons.get("void_ratio", math.nan),
                    "eps_v_consolidation": cons.get("eps_v_consolidation", math.nan),
                    "consolidation_time_s": cons.get("time_s", math.nan), "consolidation_outcome": cons.get("reason", ""),
                    "h0_m": st["h0"], "V0_m3": st["V0"], "strain_rate_per_s": test.eps_dot,
                    "platen_speed_m_per_s": st["velocity"], "d50_m": test.d50, "setup_wall_s": test.setup_wall_s,
                    "history_every_steps": test.history_every})
    # the whole model: on every rank when each holds it; gathered on rank 0 only (None on the
    # others, whose summary and figures are not kept) when the ranks each hold some particles
    view = run.whole_model(root=0)
    broken = run.broken_cie()  # the whole model's (collective)
    if view is None:
        return
    volumes = grain_volumes(view)
    summary.update(fragment_volumes(view, broken, volumes))
    stats = run.solver_stats if hasattr(run, "solver_stats") else {}
    summary["advance_wall_s"] = getattr(run, "advance_wall", math.nan)
    summary["python_wall_s"] = summary["wall_s"] - summary["advance_wall_s"]
    summary["wall_per_step_s"] = summary["advance_wall_s"] / max(summary["steps"], 1)
    summary.update(stats)
    res = {}
    if len(sh) < 5:
        summary["shear_analysis"] = f"not analysed: {len(sh)} history rows of shearing, at least 5 needed"
    else:
        try:
            res = tx.summarize(sh, sigma_3=test.cfg["triaxial"]["pressure"])
        except ConfigError as e:  # too short a shearing for the smoothed derived quantities
            summary["shear_analysis"] = f"not analysed: {e}"
        summary["shear"] = res
        summary["eps_a_end"] = sh[-1]["eps_a"]
        summary["inertial_number_max"] = max(r["inertial_number"] for r in sh)
        summary["Ek_over_W_max_shear"] = max(r["Ek_J"] / max(abs(r["W_J"] - sh[0]["W_J"]), 1e-300) for r in sh[len(sh) // 20:])
        plot_stress_strain(folder.partial("stress_strain.png"), sh, test.sample_label())
        if view.n_cie:
            plot_breakage(folder.partial("breakage.png"), sh, view.n_cie, test.sample_label())
        plot_energies(folder.partial("energy_increments.png"), sh, test.sample_label())
    for k in ("q_peak_Pa", "eps_a_peak", "peak_at_end", "E_i_Pa", "E_50_Pa", "phi_p_deg", "psi_max_deg", "D_max",
              "eps_v_end", "eps_v_max", "M"):
        summary[k] = res.get(k, math.nan)  # nan, not absent, in a shearing too short to analyse
    snaps = st["snapshots"]
    if snaps and test.rank == 0:  # rank 0 writes the run folder and holds the snapshots (take_snapshots)
        pics = [dict(s, **np.load(test.out_dir / "snapshots" / s["file"])) for s in snaps]
        if len(pics) >= 2:
            summary["shear_band"] = breakage_location(view, pics[0], pics[-1], volumes)
        plot_deformation(folder.partial("deformation.png"), test, view, pics)
        plot_cut_plane(folder.partial("cut_plane.png"), test, view, pics[-1])
        write_membrane_series(folder, test, view, pics)


# --- Fig. 10 ---------------------------------------------------------------------------------------

def grain_volumes(view) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(volume of every cell, particle of every cell, volume of every grain) [m^3], reference
    configuration; view: fdem.parallel.whole_model.WholeModel."""
    vol, poc = view.cell_volumes, view.particle_of_cell
    return vol, poc, np.bincount(poc, weights=vol, minlength=view.n_particles)


def fragment_volumes(view, broken: np.ndarray, volumes) -> dict:
    """The volumes of the grains before the test (one per particle) and of the fragments at its
    end (cells joined by intact CIEs), largest first [m^3]: the size distributions before and
    after (fdem.analysis.breakage). broken: the whole model's removed-CIE flags (run.broken_cie());
    volumes: grain_volumes(view)."""
    vol, _, grains = volumes
    pieces = np.bincount(view.fragment_labels(broken), weights=vol) if view.n_cie and broken.any() else grains
    return {"particle_volumes_m3": sorted(grains.tolist(), reverse=True),
            "fragment_volumes_m3": sorted(pieces.tolist(), reverse=True)}


def breakage_location(view, first: dict, last: dict, volumes) -> dict:
    """The band of the grains of largest non-affine displacement between two snapshots (a quarter
    of the volume) and the share of the broken CIEs in it (fdem.analysis.shear_band).
    volumes: grain_volumes(view)."""
    from fdem.analysis import shear_band

    vol, poc, grains = volumes
    cn = view.cell_nodes[:, :4]
    n = len(grains)

    def centroids(x):
        c = np.asarray(x).reshape(-1, 3)[cn].mean(axis=1) * vol[:, None]
        return np.stack([np.bincount(poc, weights=c[:, k], minlength=n) for k in range(3)], axis=1) / grains[:, None]

    band = shear_band.band_grains(shear_band.non_affine_displacement(centroids(first["x"]), centroids(last["x"]), grains),
                                  grains)
    broken = np.asarray(last["broken"], dtype=bool)
    per_grain = np.bincount(poc[view.cie_cells[broken, 0]], minlength=n) if broken.any() else np.zeros(n)
    return {**shear_band.breakage_in_band(per_grain, band, grains), "from_eps_a": first["eps_a"], "to_eps_a": last["eps_a"]}


def plot_stress_strain(path, rows: list[dict], label: str) -> None:
    plt = _plt()
    ea = 100 * np.array([r["eps_a"] for r in rows])
    q = 1e-6 * np.array([r["q_Pa"] for r in rows])
    ev = 100 * np.array([r["eps_v"] for r in rows])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(ea, q, "k-", lw=1)
    a1.set_xlabel("axial strain eps_a [%]")
    a1.set_ylabel("deviator stress q [MPa]")
    a1.set_title("(a) q - eps_a (paper Fig. 10a)")
    a2.plot(ea, ev, "k-", lw=1)
    a2.axhline(0, color="0.6", lw=0.5)
    a2.set_xlabel("axial strain eps_a [%]")
    a2.set_ylabel("volumetric strain eps_v [%] (compression > 0)")
    a2.set_title("(b) eps_v - eps_a (paper Fig. 10b)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.set_xlim(0, max(ea.max(), 1e-9))
    fig.suptitle(label, fontsize=9)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=120, format="png")
    plt.close(fig)


# --- Fig. 14 ---------------------------------------------------------------------------------------

def plot_breakage(path, rows: list[dict], n_cie: int, label: str) -> None:
    plt = _plt()
    ea = np.array([r["eps_a"] for r in rows])
    b = tx.broken_per_bin(ea, np.array([r["broken_cie"] for r in rows]), tx.BREAKAGE_STEP, n_cie)
    q = 1e-6 * np.array([r["q_Pa"] for r in rows])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    centers = 50 * (b.edges[1:] + b.edges[:-1])
    ax.bar(centers, b.count, width=100 * np.diff(b.edges) * 0.9, color="tab:red", alpha=0.8,
           label=f"CIEs broken per {100 * tx.BREAKAGE_STEP:g} % of eps_a")
    ax.set_xlabel("axial strain eps_a [%]")
    ax.set_ylabel("broken CIEs per bin")
    ax2 = ax.twinx()
    ax2.plot(100 * ea, q, "k-", lw=1, label="q [MPa]")
    frac = 100 * np.array([r["broken_fraction"] for r in rows])
    ax2.plot(100 * ea, frac / max(frac.max(), 1e-300) * max(q.max(), 1e-300), "b--", lw=1,
             label=f"accumulated broken fraction (scaled; {frac[-1]:.2f} % at the end)")
    ax2.set_ylabel("q [MPa]")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")
    ax.set_title(f"paper Fig. 14: {label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=120, format="png")
    plt.close(fig)


# --- Figs. 20-21 -----------------------------------------------------------------------------------

ENERGY_TERMS = (("W", "W_J", "work input W"), ("Es", "Es_J", "strain energy E_s"), ("Ek", "Ek_J", "kinetic E_k"),
                ("Ef", "Ef_J", "friction E_f"), ("Ed", "Ed_J", "fracture E_d"), ("Edamp", "Edamp_J", "damping"))


def plot_energies(path, rows: list[dict], label: str) -> None:
    plt = _plt()
    ea = np.array([r["eps_a"] for r in rows])
    terms = {n: np.array([r[c] for r in rows]) for n, c, _ in ENERGY_TERMS if c in rows[0]}
    inc = tx.energy_increments(ea, terms, tx.ENERGY_STEP)
    names = {n: t for n, _, t in ENERGY_TERMS}
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    centers = 50 * (inc.edges[1:] + inc.edges[:-1])
    for n, v in inc.increments.items():
        a1.plot(centers, v, lw=0.8, label=f"d{names[n]}")
    if inc.plastic is not None:
        a1.plot(centers, inc.plastic, "k:", lw=0.8, label="dE_p = dE_f + dE_k + dE_d (Eq. 18)")
    a1.set_xlabel("axial strain eps_a [%]")
    a1.set_ylabel(f"energy per {100 * tx.ENERGY_STEP:g} % of eps_a [J]")
    a1.set_title("(a) incremental energies (paper Fig. 20)", fontsize=9)
    for n, v in inc.accumulated.items():
        a2.plot(100 * inc.edges, v, lw=1, label=names[n])
    a2.set_xlabel("axial strain eps_a [%]")
    a2.set_ylabel("accumulated since the start of shearing [J]")
    a2.set_title("(b) accumulated energies (paper Fig. 21)", fontsize=9)
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(label, fontsize=9)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=120, format="png")
    plt.close(fig)


# --- Figs. 7-9 -------------------------------------------------------------------------------------

def _exterior(view):
    """(triangles (n, 3), cell of each) of the particles' exterior faces (linear triangles)."""
    from fdem.experiments.crushing_figures import surface_triangles

    mask = np.zeros((view.n_cells, 4), dtype=bool)
    mask[view.exterior_cells, view.exterior_faces] = True
    return surface_triangles(view.cell_nodes, mask, view.X)


def plot_deformation(path, test, view, pics: list[dict]) -> None:
    """The sample's surface at each snapshot, coloured by the displacement magnitude [mm]
    (paper Fig. 7), seen from -y; back faces culled."""
    plt = _plt()
    import matplotlib
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tri, _ = _exterior(view)
    X = view.X
    umax = max(float(np.linalg.norm(p["x"][:view.n_part] - X[:view.n_part], axis=1).max()) for p in pics)
    norm = matplotlib.colors.Normalize(0.0, 1e3 * max(umax, 1e-12))
    cmap = matplotlib.colormaps["jet"]
    fig = plt.figure(figsize=(2.6 * len(pics) + 1, 4.6))
    eye = np.array([0.0, -1.0, 0.0])
    R, H = 1e3 * test.radius, 1e3 * test.state["h_install"]
    for k, p in enumerate(pics):
        x = np.asarray(p["x"], dtype=float)
        u = 1e3 * np.linalg.norm(x - X, axis=1)
        P = 1e3 * x[tri]
        n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        front = n @ eye > 0
        col = cmap(norm(u[tri[front]].mean(axis=1)))
        ax = fig.add_subplot(1, len(pics), k + 1, projection="3d")
        ax.set_proj_type("ortho")
        ax.add_collection3d(Poly3DCollection(P[front], facecolors=col, edgecolors=col, linewidths=0.1))
        ax.set_xlim(-1.2 * R, 1.2 * R)
        ax.set_ylim(-1.2 * R, 1.2 * R)
        ax.set_zlim(0, H)
        ax.set_box_aspect((1, 1, H / (2.4 * R)))
        ax.view_init(elev=0, azim=-90)
        ax.set_axis_off()
        ax.set_title(f"eps_a = {100 * p['eps_a']:.1f} %", fontsize=9)
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=fig.axes, shrink=0.7, label="|u| [mm]")
    fig.suptitle(f"paper Fig. 7: {test.sample_label()}", fontsize=9)
    fig.savefig(os.fspath(path), dpi=120, format="png")
    plt.close(fig)


def cie_centroids(view, x: np.ndarray) -> np.ndarray:
    """(n_cie, 3) the centroids of the CIEs' faces (their first side) at positions x."""
    cn = view.cell_nodes
    keep = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    cells = np.asarray(view.cie_cells)[:, 0]
    faces = np.asarray(view.cie_facets)[:, 0]
    v = cn[cells[:, None], keep[faces]]
    return x[v].mean(axis=1)


def plot_cut_plane(path, test, view, pic: dict) -> None:
    """The section y = 0 at the last snapshot: tets within half an element of the plane as
    points coloured by |u| with the broken CIEs there (paper Fig. 8), and the areal density of
    the broken CIEs in that slab (paper Fig. 9)."""
    plt = _plt()
    x = np.asarray(pic["x"], dtype=float)
    X = view.X
    cn = view.cell_nodes
    c = x[cn[:, :4]].mean(axis=1)
    u = np.linalg.norm(x[cn[:, :4]] - X[cn[:, :4]], axis=2).mean(axis=1)
    h = float(np.mean(np.linalg.norm(X[cn[:, 0]] - X[cn[:, 1]], axis=1)))
    slab = np.abs(c[:, 1]) < 0.5 * h
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 6))
    sc = a1.scatter(1e3 * c[slab, 0], 1e3 * c[slab, 2], c=1e3 * u[slab], s=6, cmap="jet", marker="s", linewidths=0)
    fig.colorbar(sc, ax=a1, label="|u| [mm]", shrink=0.8)
    broken = np.asarray(pic["broken"], dtype=bool)
    title2 = "no CIEs (unbreakable)"
    if view.n_cie and broken.any():
        b = cie_centroids(view, x)[broken]
        near = np.abs(b[:, 1]) < 0.5 * h
        a1.plot(1e3 * b[near, 0], 1e3 * b[near, 2], "k.", ms=2, label=f"broken CIEs within {0.5e3 * h:.1f} mm of y = 0")
        a1.legend(fontsize=7, loc="lower right")
        R, H = test.radius, test.state["h_install"]
        hist, xe, ze = np.histogram2d(b[near, 0], b[near, 2], bins=(max(4, int(2 * R / (2 * h))), max(4, int(H / (2 * h)))),
                                      range=[[-R, R], [0, H]])
        dens = hist / ((xe[1] - xe[0]) * (ze[1] - ze[0]) * 1e6)  # per cm^2 of section
        im = a2.imshow(dens.T, origin="lower", extent=[-1e3 * R, 1e3 * R, 0, 1e3 * H], cmap="hot_r", aspect="equal")
        fig.colorbar(im, ax=a2, label="broken CIEs per cm^2 of the slab", shrink=0.8)
        title2 = f"(b) broken-CIE density in the slab (paper Fig. 9); {int(near.sum())} of {int(broken.sum())}"
    a2.set_title(title2, fontsize=9)
    a1.set_title(f"(a) section y = 0 at eps_a = {100 * pic['eps_a']:.1f} % (paper Fig. 8)", fontsize=9)
    for a in (a1, a2):
        a.set_xlabel("x [mm]")
        a.set_ylabel("z [mm]")
        a.set_aspect("equal")
    fig.suptitle(test.sample_label(), fontsize=9)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=120, format="png")
    plt.close(fig)


def write_membrane_series(folder, test, view, pics: list[dict]) -> None:
    """membrane/membrane_XX.vtu (triangles, displacement) at the snapshots and membrane.pvd."""
    d = folder.path / "membrane"
    d.mkdir(exist_ok=True)
    tri = test.membrane.mesh.triangles
    X = test.membrane.mesh.X
    frames = []
    for k, p in enumerate(pics):
        x = np.asarray(p["x"], dtype=float)[view.n_part:]
        name = f"membrane_{k:02d}.vtu"
        output.write_triangles_vtu(d / name, X, tri, {"displacement": x - X})
        frames.append((p["eps_a"], name))
    rows = "".join(f'  <DataSet timestep="{e:.6e}" file="membrane/{f}"/>\n' for e, f in frames)
    (folder.path / "membrane.pvd").write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n'
                                             f"{rows}</Collection>\n</VTKFile>\n")
