// The membrane materials shared by the law and element tests: Ogden (1972)'s fit to Treloar's
// data, mu = (0.63, 0.0012, -0.01) MPa, alpha = (1.3, 5, -2) (docs/sources.md [S25], [S26]),
// and the neo-Hookean law with the same initial shear modulus mu0 = 0.4225 MPa; latex-like
// thickness 1 mm and density 1100 kg/m^3.
#pragma once
#include <Eigen/Dense>

#include "fdem/membrane/law.hpp"

namespace fdem_test {

inline fdem::membrane::Params treloar(fdem::membrane::Compression c) {
  fdem::membrane::Params p;
  p.law = fdem::membrane::Law::Ogden;
  p.compression = c;
  p.n_terms = 3;
  const double mu[3] = {0.63e6, 0.0012e6, -0.01e6}, alpha[3] = {1.3, 5.0, -2.0};
  for (int k = 0; k < 3; ++k) {
    p.mu[k] = mu[k];
    p.alpha[k] = alpha[k];
  }
  p.thickness = 1e-3;
  p.density = 1100.0;
  return p;
}

inline fdem::membrane::Params neo_hookean(fdem::membrane::Compression c) {
  fdem::membrane::Params p;
  p.law = fdem::membrane::Law::NeoHookean;
  p.compression = c;
  p.shear_modulus = 0.4225e6;
  p.thickness = 1e-3;
  p.density = 1100.0;
  return p;
}

// C = Q diag(c1, c2) Q^T with Q the rotation by angle th, as (C11, C22, C12).
inline void rotated_C(double c1, double c2, double th, double* C) {
  const double c = std::cos(th), s = std::sin(th);
  C[0] = c1 * c * c + c2 * s * s;
  C[1] = c1 * s * s + c2 * c * c;
  C[2] = (c1 - c2) * c * s;
}

}  // namespace fdem_test
