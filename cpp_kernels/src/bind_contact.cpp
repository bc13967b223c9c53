// Bindings of fdem::contact (fdem._kernels.contact): thin wrappers, array checks only.
#include <limits>
#include <memory>

#include "bindings.hpp"
#include "fdem/contact/cylinder_wall.hpp"
#include "fdem/contact/driver.hpp"

namespace fdem::bindings {

namespace {
std::shared_ptr<contact::Driver> make_contact(carray<double> X, carray<std::int32_t> cells, carray<std::int32_t> vertices,
                                              carray<std::int32_t> particle, carray<std::int32_t> ext_cells, carray<std::int32_t> ext_faces,
                                              carray<std::int32_t> cie_cells, const contact::Params& p) {
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  require(cells.ndim() == 2 && (cells.shape(1) == 4 || cells.shape(1) == 10), "cells must be (n_cells, 4 or 10)");
  require(vertices.ndim() == 2 && vertices.shape(0) == cells.shape(0) && vertices.shape(1) == 4, "vertices must be (n_cells, 4)");
  require(particle.size() == cells.shape(0), "particle needs one value per cell");
  require(ext_cells.size() == ext_faces.size(), "ext_cells and ext_faces must have the same length");
  require(cie_cells.size() % 2 == 0 && (cie_cells.size() == 0 || (cie_cells.ndim() == 2 && cie_cells.shape(1) == 2)), "cie_cells must be (n_cie, 2)");
  auto d = std::make_shared<contact::Driver>();
  d->setup(X.shape(0), X.data(), cells.data(), static_cast<int>(cells.shape(1)), cells.shape(0), vertices.data(), particle.data(),
           ext_cells.data(), ext_faces.data(), ext_cells.size(), cie_cells.data(), cie_cells.size() / 2, p);
  return d;
}

}  // namespace

void bind_contact(py::module_ m) {
  m.doc() = "contact between tets (potential contact, Coulomb friction) and with rigid platens (paper Sect. 2.1)";
  py::class_<contact::FrictionCoefficients>(m, "FrictionCoefficients", "Coulomb coefficients per pair type, set by field name")
      .def(py::init<>())
      .def_readwrite("particle_particle", &contact::FrictionCoefficients::particle_particle)
      .def_readwrite("particle_platen", &contact::FrictionCoefficients::particle_platen)
      .def_readwrite("broken_interface", &contact::FrictionCoefficients::broken_interface);
  py::class_<contact::Params>(m, "Params", "contact parameters, set by field name")
      .def(py::init<>())
      .def_readwrite("eps_p", &contact::Params::eps_p)
      .def_readwrite("kt_ratio", &contact::Params::kt_ratio)
      .def_readwrite("buffer", &contact::Params::buffer)
      .def_readwrite("mu", &contact::Params::mu);

  py::class_<contact::Driver, core::ForceTerm, std::shared_ptr<contact::Driver>>(m, "Driver")
      .def(py::init(&make_contact), py::arg("X"), py::arg("cells"), py::arg("vertices"), py::arg("particle"), py::arg("ext_cells"),
           py::arg("ext_faces"), py::arg("cie_cells"), py::arg("params"))
      .def("copy", [](const contact::Driver& d) { return std::make_shared<contact::Driver>(d); }, "an independent copy (same state)")
      .def("set_partition", [](contact::Driver& d, const parallel::Communicator& c, carray<std::int32_t> particle_owner, carray<std::int32_t> cie_global,
                               carray<std::int32_t> cie_place) {
            d.set_partition(c, particle_owner.data(), particle_owner.size(), cie_global.data(), cie_global.size(), cie_place.size() ? cie_place.data() : nullptr, cie_place.size());
          }, py::arg("comm"), py::arg("particle_owner"), py::arg("cie_global"), py::arg("cie_place"),
           "distribute over the ranks of comm (docs/parallel.md): the rank of each particle, this rank's CIEs in the topology's numbering, "
           "the place of every topology CIE among its owner's")
      .def("repartition", [](contact::Driver& d, carray<std::int32_t> particle_owner, carray<std::int32_t> cie_global, carray<std::int32_t> cie_place) {
            d.repartition(particle_owner.data(), particle_owner.size(), cie_global.data(), cie_global.size(), cie_place.size() ? cie_place.data() : nullptr, cie_place.size());
          }, py::arg("particle_owner"), py::arg("cie_global"), py::arg("cie_place"),
           "MPI migration (docs/parallel.md): the particles' new ranks and this rank's CIEs now; then merge_couples, attach_cohesive")
      .def("set_ghost_elements", &contact::Driver::set_ghost_elements, py::arg("on"),
           "each rank's model holds its own particles; the others' elements near them come as ghost copies at every search "
           "(after set_partition; docs/parallel.md)")
      .def_property_readonly("n_ghost_elements", &contact::Driver::n_ghost_elements, "other ranks' elements received at the last search")
      .def("set_global_numbers", [](contact::Driver& d, carray<std::int32_t> nodes, carray<std::int32_t> elements) {
            d.set_global_numbers(nodes.data(), nodes.size(), elements.data(), elements.size());
          }, py::arg("nodes"), py::arg("elements"),
           "the whole model's numbers of this model's nodes and contact elements (increasing), by which the ranks name what they exchange")
      .def("couple_records", [](const contact::Driver& d) {
            const std::vector<std::uint8_t> b = d.couple_records();
            return py::bytes(reinterpret_cast<const char*>(b.data()), b.size());
          }, "this rank's couples and friction springs (MPI migration)")
      .def("merge_couples", [](contact::Driver& d, const std::vector<py::bytes>& parts) {
            std::vector<std::vector<std::uint8_t>> p;
            for (const py::bytes& b : parts) {
              const std::string s = b;
              p.emplace_back(s.begin(), s.end());
            }
            d.merge_couples(p);
          }, py::arg("parts"), "every rank's couple_records in rank order: this rank keeps its couples (after repartition)")
      .def_property_readonly("distributed", &contact::Driver::distributed)
      .def_property_readonly("n_ghost_nodes", &contact::Driver::n_ghost_nodes, "nodes of other ranks this rank reads at every step")
      .def("attach_cohesive", &contact::Driver::attach_cohesive, py::arg("cohesive"),
           "the cohesive elements whose removals free faces (the CIEs the driver was built with)")
      .def("add_platen", [](contact::Driver& d, carray<double> point, carray<double> normal, double k) {
            return d.add_platen(vec3(point, "point"), vec3(normal, "normal"), k);
          }, py::arg("point"), py::arg("normal"), py::arg("penalty"))
      .def("set_platen_path", [](contact::Driver& d, std::size_t k, carray<double> t, carray<double> u, carray<double> v_after) {
            require(u.size() == 3 * t.size(), "one displacement (3 components) per time");
            d.set_platen_path(k, static_cast<std::size_t>(t.size()), t.data(), u.data(), vec3(v_after, "v_after"));
          }, py::arg("platen"), py::arg("times"), py::arg("displacements"), py::arg("v_after"))
      .def("set_platen_servo", &contact::Driver::set_platen_servo, py::arg("platen"), py::arg("target"), py::arg("gain"),
           py::arg("vmax"), py::arg("limit") = std::numeric_limits<double>::infinity(),
           "stress control: v = clamp(gain (target - N), +-vmax) along the normal [N, m/(s N), m/s], advancing to u.n <= limit [m] at most")
      .def("update", [](contact::Driver& d, carray<double> x, carray<double> v, double dt, double t) {
            require(x.size() == 3 * d.topo.n_nodes && v.size() == x.size(), "x and v must be (n_nodes, 3)");
            require(d.topo.n_cie == 0, "update() from Python is for runs without CIEs");
            py::gil_scoped_release release;
            d.update(x.data(), v.data(), dt, t, nullptr, 0);
          }, py::arg("x"), py::arg("v"), py::arg("dt"), py::arg("t"), "one contact update (advances friction) at positions x")
      .def("forces", [](const contact::Driver& d) {
            py::array_t<double> f({py::ssize_t(d.topo.n_nodes), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            d.add_forces(f.mutable_data(), 1.0);
            return f;
          }, "contact forces on the nodes of the last update, (n_nodes, 3)")
      .def_property_readonly("n_elements", [](const contact::Driver& d) { return d.topo.n_elems; })
      .def_property_readonly("n_nodes", [](const contact::Driver& d) { return d.topo.n_nodes; })
      .def_property_readonly("n_active", [](const contact::Driver& d) { return d.topo.active.size(); })
      .def_property_readonly("n_platens", [](const contact::Driver& d) { return d.platens.size(); })
      .def_property_readonly("eps_p", [](const contact::Driver& d) { return d.params.eps_p; })
      .def_property_readonly("buffer", [](const contact::Driver& d) { return d.params.buffer; })
      .def_property_readonly("mean_face_height", &contact::Driver::mean_face_height)
      .def_property_readonly("min_face_height", &contact::Driver::min_face_height)
      .def("set_min_face_height", &contact::Driver::set_min_face_height, py::arg("h"),
           "the whole model's min face height [m] (a model of some of its particles)")
      .def("face_heights", [](const contact::Driver& d) {
            std::vector<std::int32_t> e;
            std::vector<double> h;
            d.face_heights(e, h);
            return py::make_tuple(py::array_t<std::int32_t>(py::ssize_t(e.size()), e.data()), py::array_t<double>(py::ssize_t(h.size()), h.data()));
          }, "(elements, heights [m]) of the faces that are or may become contact surface (the terms of mean_face_height)")
      .def("penalty_energy", &contact::Driver::penalty_energy)
      .def("spring_energy", &contact::Driver::spring_energy)
      .def("stored_energy", &contact::Driver::stored_energy)
      .def("friction_dissipation", &contact::Driver::friction_dissipation)
      .def("platen_work", &contact::Driver::platen_work)
      .def("pairs", [](const contact::Driver& d) {
            py::array_t<std::int32_t> out({py::ssize_t(d.pairs().size()), py::ssize_t(2)});
            for (std::size_t k = 0; k < d.pairs().size(); ++k) { out.mutable_data()[2 * k] = d.pairs()[k].i; out.mutable_data()[2 * k + 1] = d.pairs()[k].j; }
            return out;
          }, "(n, 2) candidate pairs of contact elements (sub-tet 8c + k of cell c for 10-node cells); ids from n_elements on are ghost elements (set_ghost_elements), numbered anew at every search")
      .def("pair_work_flags", [](const contact::Driver& d) {
            const std::vector<std::uint8_t> f = d.pair_work_flags();
            return py::array_t<std::uint8_t>(py::ssize_t(f.size()), f.data());
          }, "(n,) uint8 per candidate pair (the order of pairs()): bit 0 = its last update ran the exact test, bit 1 = it touches")
      .def_property_readonly("element_nodes", [](const contact::Driver& d) {
            py::array_t<std::int32_t> out({py::ssize_t(d.topo.n_elems), py::ssize_t(4)});
            std::copy(d.topo.elem_nodes.begin(), d.topo.elem_nodes.end(), out.mutable_data());
            return out;
          }, "(n_elements, 4) node ids of the contact elements (a copy)")
      .def_property_readonly("active_elements", [](const contact::Driver& d) {
            return py::array_t<std::int32_t>(py::ssize_t(d.topo.active.size()), d.topo.active.data());
          }, "ids of the contact elements that take part now (a copy)")
      .def("platen", [](const contact::Driver& d, std::size_t k) {
            require(k < d.platens.size(), "no such platen");
            const contact::Platen& p = d.platens[k];
            py::dict out;
            out["point"] = copy3(p.point(p.u)); out["normal"] = copy3(p.normal); out["penalty"] = p.penalty;
            out["displacement"] = copy3(p.u); out["force"] = copy3(p.force); out["normal_force"] = p.normal_force; out["work"] = p.work;
            return out;
          }, "state of platen k at the last update: force = force of the platen on the particles [N]")
      .def("request_search", &contact::Driver::request_search, "search at the next update whatever moved (benchmarks)")
      .def("stats", [](const contact::Driver& d) {
            const contact::Stats& s = d.stats;
            py::dict out;
            out["pairs"] = s.pairs; out["platen_pairs"] = s.platen_pairs; out["touching"] = s.touching;
            out["touching_platen"] = s.touching_platen; out["active"] = s.active; out["searches"] = s.searches;
            out["updates"] = s.updates; out["degenerate"] = s.degenerate; out["t_search"] = s.t_search;
            out["t_narrow"] = s.t_narrow; out["t_update"] = s.t_update; out["exact_tests"] = d.exact_tests();
            out["entry_energy"] = s.entry_energy; out["entry_energy_max"] = s.entry_energy_max;
            out["entries_touching"] = s.entries_touching;
            return out;
          });

  m.def("tet_pair_contact", [](carray<double> xa, carray<double> xb, double eps_p) {
        require(xa.size() == 12 && xb.size() == 12, "xa and xb must be (4, 3)");
        contact::Mat34 a, b;
        for (int k = 0; k < 4; ++k)
          for (int d = 0; d < 3; ++d) { a(d, k) = xa.data()[3 * k + d]; b(d, k) = xb.data()[3 * k + d]; }
        const contact::TetPairResult r = contact::tet_tet_contact(a, b, eps_p);
        py::dict out;
        out["energy"] = r.energy; out["overlap_volume"] = r.overlap_volume; out["force_b"] = copy3(r.force_b);
        out["in_contact"] = r.in_contact;
        return out;
      }, py::arg("xa"), py::arg("xb"), py::arg("eps_p"), "potential contact of two 4-node tets (rows = nodes): energy, overlap, force on b");


  py::class_<contact::CylinderWall, core::ForceTerm, std::shared_ptr<contact::CylinderWall>>(m, "CylinderWall")
      .def(py::init([](carray<std::int32_t> nodes, carray<double> area, std::ptrdiff_t n_nodes, double cx, double cy, double R, double k) {
             require(nodes.ndim() == 1 && area.ndim() == 1 && nodes.size() == area.size(), "one area per node");
             auto w = std::make_shared<contact::CylinderWall>();
             w->setup(nodes.data(), area.data(), nodes.size(), n_nodes, cx, cy, R, k);
             return w;
           }), py::arg("nodes"), py::arg("area"), py::arg("n_nodes"), py::arg("cx"), py::arg("cy"), py::arg("radius"), py::arg("penalty"),
           "a rigid frictionless wall of the given radius around the vertical axis through (cx, cy), acting on the nodes")
      .def_property_readonly("radial_force", &contact::CylinderWall::radial_force, "sum of the radial forces at the last compute [N]")
      .def_property_readonly("touching", &contact::CylinderWall::touching)
      .def_readonly("radius", &contact::CylinderWall::radius)
      .def_readonly("penalty", &contact::CylinderWall::penalty);
}

}  // namespace fdem::bindings
