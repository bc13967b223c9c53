// Bindings of fdem::membrane (fdem._kernels.membrane): the membrane triangles and their contact
// with the particles. Thin wrappers, array checks only.
#include <memory>

#include "bindings.hpp"
#include "fdem/parallel/communicator.hpp"
#include "fdem/membrane/contact.hpp"
#include "fdem/membrane/elements.hpp"

namespace fdem::bindings {

namespace {

std::vector<double> three(const double* a) { return {a[0], a[1], a[2]}; }
void set_three(double* a, const std::vector<double>& v, const char* what) {
  require(v.size() <= static_cast<std::size_t>(membrane::kMaxTerms), std::string(what) + " takes at most 3 values");
  for (int k = 0; k < membrane::kMaxTerms; ++k) a[k] = k < static_cast<int>(v.size()) ? v[static_cast<std::size_t>(k)] : membrane::kUnset;
}

std::shared_ptr<membrane::Elements> make_elements(carray<std::int32_t> tri, carray<double> X, const membrane::Params& p) {
  require(tri.ndim() == 2 && tri.shape(1) == 3, "triangles must be (n, 3) node ids");
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  auto e = std::make_shared<membrane::Elements>();
  e->setup(tri.data(), tri.shape(0), X.data(), X.shape(0), p);
  return e;
}

std::shared_ptr<membrane::ParticleContact> make_contact(carray<std::int32_t> mtri, carray<double> X, const membrane::ContactParams& p,
                                                        std::optional<carray<std::int32_t>> ptri) {
  require(mtri.ndim() == 2 && mtri.shape(1) == 3, "membrane triangles must be (n, 3) node ids");
  require(X.ndim() == 2 && X.shape(1) == 3, "X must be (n_nodes, 3)");
  auto c = std::make_shared<membrane::ParticleContact>();
  c->setup(mtri.data(), mtri.shape(0), X.data(), X.shape(0), p);
  if (ptri) {
    require(ptri->size() == 0 || (ptri->ndim() == 2 && ptri->shape(1) == 3), "particle triangles must be (n, 3) node ids");
    c->set_particle_surface(ptri->data(), ptri->size() / 3);
  }
  return c;
}

template <class T>
py::array_t<T> copy_rows(const std::vector<T>& v, py::ssize_t cols) {
  py::array_t<T> out({static_cast<py::ssize_t>(v.size()) / cols, cols});
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

}  // namespace

void bind_membrane(py::module_ m) {
  m.doc() = "membrane triangles (incompressible plane-stress Ogden / neo-Hookean, tension field) and their contact with the particles (paper Sect. 4.2)";
  py::enum_<membrane::Law>(m, "Law").value("NeoHookean", membrane::Law::NeoHookean).value("Ogden", membrane::Law::Ogden);
  py::enum_<membrane::Compression>(m, "Compression")
      .value("TensionField", membrane::Compression::TensionField)
      .value("Plain", membrane::Compression::Plain);
  py::enum_<membrane::State>(m, "State").value("Taut", membrane::State::Taut).value("Wrinkled", membrane::State::Wrinkled).value("Slack", membrane::State::Slack);

  py::class_<membrane::Params>(m, "Params", "membrane law, thickness and density, set by field name (every value starts unset)")
      .def(py::init<>())
      .def_readwrite("law", &membrane::Params::law)
      .def_readwrite("compression", &membrane::Params::compression)
      .def_readwrite("shear_modulus", &membrane::Params::shear_modulus)
      .def_readwrite("n_terms", &membrane::Params::n_terms)
      .def_property("mu", [](const membrane::Params& p) { return three(p.mu); }, [](membrane::Params& p, const std::vector<double>& v) { set_three(p.mu, v, "mu"); },
                    "Ogden mu_p [Pa] (up to 3)")
      .def_property("alpha", [](const membrane::Params& p) { return three(p.alpha); },
                    [](membrane::Params& p, const std::vector<double>& v) { set_three(p.alpha, v, "alpha"); }, "Ogden alpha_p (up to 3)")
      .def_readwrite("thickness", &membrane::Params::thickness)
      .def_readwrite("density", &membrane::Params::density)
      .def("validate", [](const membrane::Params& p) { membrane::validate(p); })
      .def_property_readonly("initial_shear_modulus", [](const membrane::Params& p) { return membrane::initial_shear_modulus(membrane::terms(p)); },
                             "mu0 = 1/2 sum mu_p alpha_p [Pa] (validates)");
  m.def("uniaxial_stress", [](const membrane::Params& p, double l) { return membrane::uniaxial_stress(membrane::terms(p), l); }, py::arg("params"), py::arg("stretch"));
  m.def("equibiaxial_stress", [](const membrane::Params& p, double l) { return membrane::equibiaxial_stress(membrane::terms(p), l); }, py::arg("params"), py::arg("stretch"));
  m.def("cauchy_stress", [](const membrane::Params& p, double li, double l3) { return membrane::cauchy_stress(membrane::terms(p), li, l3); }, py::arg("params"),
        py::arg("stretch"), py::arg("thickness_stretch"), "principal Cauchy stress sum mu_p (l_i^a_p - l_3^a_p) [Pa]");

  py::class_<membrane::Elements, core::ForceTerm, std::shared_ptr<membrane::Elements>>(m, "Elements")
      .def(py::init(&make_elements), py::arg("triangles"), py::arg("X"), py::arg("params"),
           "membrane triangles (n, 3) into a layout of n_nodes nodes with reference positions X (n_nodes, 3)")
      .def("update", [](membrane::Elements& e, carray<double> x) {
            require(x.size() == 3 * e.n_nodes(), "x must be (n_nodes, 3)");
            require(!e.distributed(), "membrane: update() of a membrane shared out over MPI ranks computes only this rank's triangles; use compute()");
            std::ptrdiff_t bad;
            {
              py::gil_scoped_release release;
              bad = e.update(x.data());
            }
            return bad;
          }, py::arg("x"), "forces and energies at positions x; -1 or the lowest triangle that could not be evaluated")
      .def("forces", [](const membrane::Elements& e) {
            py::array_t<double> f({py::ssize_t(e.n_nodes()), py::ssize_t(3)});
            std::fill(f.mutable_data(), f.mutable_data() + f.size(), 0.0);
            e.add_forces(f.mutable_data());
            return f;
          }, "membrane forces on the nodes (-dU/dx) of the last update, (n_nodes, 3) [N]")
      .def("resultant_force", [](const membrane::Elements& e, carray<std::int32_t> nodes) {
            double out[3];
            e.resultant_force(nodes.data(), nodes.size(), out);
            return copy3(Eigen::Vector3d(out[0], out[1], out[2]));
          }, py::arg("nodes"), "sum of the membrane forces on the given nodes [N] (an end ring: the force on its platen)")
      .def("stored_energy", &membrane::Elements::stored_energy)
      .def("set_partition", [](membrane::Elements& e, const parallel::Communicator& c, carray<std::int32_t> owner) {
            e.set_partition(c, owner.data(), owner.size());
          }, py::arg("comm"), py::arg("owner"),
          "MPI ranks: owner (n_nodes,) the rank of each membrane node; this rank computes the triangles at its nodes, and "
          "compute() shares the node forces and energies (collective; docs/parallel.md)")
      .def("share_output", [](membrane::Elements& e) {
            py::gil_scoped_release release;
            e.share_output();
          }, "MPI ranks: gathers every rank's per-triangle output (stretch, stress, direction, state); collective")
      .def_property_readonly("distributed", &membrane::Elements::distributed)
      .def_property_readonly("n_active_triangles", &membrane::Elements::n_active_triangles, "the triangles this rank computes")
      .def("lumped_mass", [](const membrane::Elements& e) { return py::array_t<double>(py::cast(e.lumped_mass())); }, "rho t0 A0/3 per vertex, (n_nodes,) [kg]")
      .def("element_omega2", [](const membrane::Elements& e) { return py::array_t<double>(py::cast(e.element_omega2())); })
      .def("element_bound", [](const membrane::Elements& e) { return e.omega2_bound(); }, "max element omega^2 with the own lumped masses [1/s^2]")
      .def_property_readonly("n_triangles", &membrane::Elements::n_triangles)
      .def_property_readonly("n_nodes", &membrane::Elements::n_nodes)
      .def_property_readonly("triangles", [](const membrane::Elements& e) { return copy_rows(e.triangles(), 3); })
      .def_property_readonly("reference_area", [](const membrane::Elements& e) { return py::array_t<double>(py::cast(e.reference_area())); })
      .def_property_readonly("stretch", [](const membrane::Elements& e) { return copy_rows(e.stretch(), 3); }, "(n_tri, 3): lambda1 >= lambda2, lambda3")
      .def_property_readonly("stress", [](const membrane::Elements& e) { return copy_rows(e.stress(), 2); }, "(n_tri, 2) principal Cauchy stresses [Pa]")
      .def_property_readonly("direction", [](const membrane::Elements& e) { return copy_rows(e.direction(), 3); }, "(n_tri, 3) current unit vector of lambda1")
      .def_property_readonly("state", [](const membrane::Elements& e) {
            py::array_t<std::uint8_t> out(static_cast<py::ssize_t>(e.state().size()));
            std::copy(e.state().begin(), e.state().end(), out.mutable_data());
            return out;
          }, "(n_tri,) 0 taut, 1 wrinkled, 2 slack")
      .def_property_readonly("energies", [](const membrane::Elements& e) { return py::array_t<double>(py::cast(e.energies())); });

  py::class_<membrane::ContactParams>(m, "ContactParams", "membrane-particle contact parameters, set by field name (every value starts unset)")
      .def(py::init<>())
      .def_readwrite("penalty", &membrane::ContactParams::penalty)
      .def_readwrite("skin", &membrane::ContactParams::skin)
      .def_readwrite("buffer", &membrane::ContactParams::buffer)
      .def_readwrite("friction", &membrane::ContactParams::friction)
      .def_readwrite("kt_ratio", &membrane::ContactParams::kt_ratio)
      .def_readwrite("feature_angle", &membrane::ContactParams::feature_angle)
      .def("validate", &membrane::ContactParams::validate);

  py::class_<membrane::ParticleContact, core::ForceTerm, std::shared_ptr<membrane::ParticleContact>>(m, "ParticleContact")
      .def(py::init(&make_contact), py::arg("membrane_triangles"), py::arg("X"), py::arg("params"), py::arg("particle_triangles") = py::none(),
           "contact of the membrane triangles with the particle surface triangles (both (n, 3), outward) on a layout with reference positions X")
      .def("set_partition", &membrane::ParticleContact::set_partition, py::arg("comm"),
           "MPI ranks (docs/parallel.md): the membrane nodes' contact forces summed over the ranks at every step")
      .def("couple_records", [](const membrane::ParticleContact& c) {
            const std::vector<std::uint8_t> b = c.couple_records();
            return py::bytes(reinterpret_cast<const char*>(b.data()), b.size());
          }, "this rank's couples and friction springs (MPI migration)")
      .def("migrate", [](membrane::ParticleContact& c, const std::vector<py::bytes>& parts, carray<std::uint8_t> own, carray<std::int32_t> tri) {
            require(own.size() == c.term_nodes(), "own must have one flag per node");
            require(tri.size() == 0 || (tri.ndim() == 2 && tri.shape(1) == 3), "particle triangles must be (n, 3) node ids");
            std::vector<std::vector<std::uint8_t>> p;
            for (const py::bytes& b : parts) {
              const std::string s = b;
              p.emplace_back(s.begin(), s.end());
            }
            c.migrate(p, own.data(), tri.data(), tri.size() / 3);
          }, py::arg("parts"), py::arg("own"), py::arg("triangles"),
           "MPI migration (docs/parallel.md): this rank's particle surface now and its couples among every rank's couple_records")
      .def("set_particle_surface", [](membrane::ParticleContact& c, carray<std::int32_t> tri) {
            require(tri.size() == 0 || (tri.ndim() == 2 && tri.shape(1) == 3), "particle triangles must be (n, 3) node ids");
            c.set_particle_surface(tri.data(), tri.size() / 3);
          }, py::arg("triangles"), "replace the particle surface (exterior and fracture faces); used from the next compute")
      .def("compute", [](membrane::ParticleContact& c, carray<double> x, std::optional<carray<double>> v, double dt, double t) {
            require(x.size() == 3 * c.term_nodes(), "x must be (n_nodes, 3)");
            if (v) require(v->size() == x.size(), "v must be (n_nodes, 3)");
            core::StepState s;
            s.x = x.data();
            s.v_half = v ? v->data() : nullptr;
            s.dt = dt;
            s.t = t;
            py::gil_scoped_release release;
            c.compute(s);
          }, py::arg("x"), py::arg("v") = py::none(), py::arg("dt") = 0.0, py::arg("t") = 0.0,
          "one contact step at positions x (velocities v_{n-1/2} and dt for friction; without v no friction)")
      .def("penalty_energy_at", [](const membrane::ParticleContact& c, carray<double> x) {
            require(x.size() == 3 * c.term_nodes(), "x must be (n_nodes, 3)");
            return c.penalty_energy_at(x.data());
          }, py::arg("x"), "penalty energy of the current candidate couples at x (no state change) [J]")
      .def("penalty_energy", &membrane::ParticleContact::penalty_energy)
      .def("spring_energy", &membrane::ParticleContact::spring_energy)
      .def("friction_dissipation", &membrane::ParticleContact::friction_dissipation)
      .def("couple_dissipation", [](const membrane::ParticleContact& c) {
            const std::vector<double>& d = c.couple_dissipation();
            py::array_t<double> diss(py::ssize_t(d.size()));
            py::array_t<std::int32_t> kind(py::ssize_t(d.size())), nodes({py::ssize_t(d.size()), py::ssize_t(4)});
            for (std::size_t q = 0; q < d.size(); ++q) {
              diss.mutable_data()[q] = d[q];
              kind.mutable_data()[q] = c.couple_kind(q);
              for (int k = 0; k < 4; ++k) nodes.mutable_data()[4 * q + k] = c.couple_nodes()[4 * q + k];
            }
            return py::make_tuple(diss, kind, nodes);
          }, "per couple at the last compute (diagnostics): friction dissipation [J], kind (0 node-on-membrane, 1 membrane-on-particle, 2 edge-edge), node ids (n, 4)")
      .def("surface_work", &membrane::ParticleContact::surface_work)
      .def_property_readonly("touching", &membrane::ParticleContact::touching, "couples in contact at the last compute")
      .def_property_readonly("node_area", [](const membrane::ParticleContact& c) { return py::array_t<double>(py::cast(c.node_area())); })
      .def_property_readonly("feature_edges", [](const membrane::ParticleContact& c) { return copy_rows(c.feature_edges(), 2); })
      .def_property_readonly("particle_nodes", [](const membrane::ParticleContact& c) { return py::array_t<std::int32_t>(py::cast(c.particle_nodes())); })
      .def_property_readonly("penalty", [](const membrane::ParticleContact& c) { return c.params().penalty; })
      .def_property_readonly("skin", [](const membrane::ParticleContact& c) { return c.params().skin; })
      .def("request_search", &membrane::ParticleContact::request_search, "search at the next update whatever moved (benchmarks)")
      .def("stats", [](const membrane::ParticleContact& c) {
            const membrane::ContactStats& s = c.stats();
            py::dict out;
            const char* kinds[3] = {"node_on_membrane", "membrane_on_particle", "edge_edge"};
            for (int k = 0; k < 3; ++k) {
              out[py::str(std::string("couples_") + kinds[k])] = s.couples[k];
              out[py::str(std::string("touching_") + kinds[k])] = s.touching[k];
            }
            out["searches"] = s.searches; out["computes"] = s.computes; out["evaluated"] = s.evaluated; out["degenerate"] = s.degenerate; out["crossed"] = s.crossed;
            out["surface_changes"] = s.surface_changes; out["min_distance"] = s.min_distance;
            out["particle_nodes"] = s.particle_nodes; out["particle_triangles"] = s.particle_triangles; out["feature_edges"] = s.feature_edges;
            out["membrane_nodes"] = s.membrane_nodes; out["membrane_triangles"] = s.membrane_triangles; out["membrane_edges"] = s.membrane_edges;
            return out;
          }, "search and contact statistics (min_distance of the couples in contact [m], crossed couples: 0 unless the skin gave way)");
}

}  // namespace fdem::bindings
