// The consistent accelerations and multipliers at a state (DaeSystem::accelerations): the start
// and every restart of an MBD run (a breakpoint where a drive law jumps, a resumed run), the FE
// path's initial multipliers. Solves
//   [M  G^T] [a     ]   [Q    ]
//   [G  0  ] [lambda] = [gamma]
// over the rows the system keeps (removed rows: lambda = 0), by an LU with partial pivoting: dense
// up to kDenseSaddleMax unknowns, else Eigen's sparse LU (COLAMD). Where that system is singular
// (an exactly zero pivot, or a solution that is not finite: dependent rows, a singular
// configuration; LAPACK's and SuperLU's failures, as the Python solve had them) lambda comes from the regularized normal equations
//   (G M^-1 G^T + eps I) lambda = G M^-1 Q - gamma,  eps = kReg x the largest diagonal entry,
// a least-squares lambda (solvers/assembly.py's module docstring says why), and a = M^-1 (Q - G^T lambda).
#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>
#include <vector>

#include "twinbody/dae_system.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

namespace {

constexpr double kReg = 1e-12;  // regularization of G M^-1 G^T, x its largest diagonal entry

using Triplets = std::vector<Eigen::Triplet<double>>;

// the entries of M (inverse: of M^-1): the masses on the diagonal, a spatial body's inertia block
Triplets mass_triplets(const Model& m, bool inverse = false) {
  Triplets t;
  std::vector<bool> block(m.nv, false);
  for (const auto& [iv, J] : inertia_blocks(m)) {
    const Eigen::Matrix3d B = inverse ? Eigen::Matrix3d(J.inverse()) : Eigen::Matrix3d(J);
    for (int r = 0; r < 3; ++r) {
      block[iv + r] = true;
      for (int c = 0; c < 3; ++c) t.emplace_back(iv + r, iv + c, B(r, c));
    }
  }
  for (int i = 0; i < m.nv; ++i)
    if (!block[i]) t.emplace_back(i, i, inverse ? 1.0 / m.mass[i] : m.mass[i]);
  return t;
}

// The regularized least-squares solve (the header comment): lambda into y, a into a
void least_squares(const Model& m, const Eigen::SparseMatrix<double>& G, const Vec& Q, const Vec& gamma, bool dense,
                   Vec& a, Vec& y) {
  const Triplets mi = mass_triplets(m, true);
  Eigen::SparseMatrix<double> Mi(m.nv, m.nv);
  Mi.setFromTriplets(mi.begin(), mi.end());
  const Eigen::SparseMatrix<double> A = G * Mi * Eigen::SparseMatrix<double>(G.transpose());
  const Vec rhs = G * (Mi * Q) - gamma;
  const double dmax = A.diagonal().size() ? A.diagonal().maxCoeff() : 0.0;
  const double eps = kReg * (dmax > 0 ? dmax : 1.0);
  Eigen::SparseMatrix<double> I(A.rows(), A.cols());
  I.setIdentity();
  const Eigen::SparseMatrix<double> Ar = A + eps * I;
  if (dense) {
    y = Eigen::MatrixXd(Ar).partialPivLu().solve(rhs);
  } else {
    Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu(Ar);
    y = lu.info() == Eigen::Success ? Vec(lu.solve(rhs)) : Vec::Constant(rhs.size(), NAN);
  }
  a = Mi * (Q - G.transpose() * y);
}

}  // namespace

void DaeSystem::accelerations(double t, const double* q, const double* v, double* a_out, double* lam_out,
                              int structure) {
  const Model& m = model;
  const int nv = m.nv, nc = m.nc;
  update_frames(m, data, q, v);
  eval_forces(m, data, t);
  const Vec Q = data.Q;
  eval_joints(m, data, t);
  // the kept rows' G (in for_each_G_entry's order, duplicates summed) and gamma
  std::vector<int> kept(nc, -1);
  int nk = 0;
  for (int r = 0; r < nc; ++r)
    if (!layout.is_removed(r)) kept[r] = nk++;
  Vec gamma(nk);
  for (size_t j = 0; j < m.joints.size(); ++j)
    for (int r = 0; r < m.joints[j].rows; ++r) {
      const int row = kept[m.joints[j].row + r];
      if (row >= 0) gamma[row] = data.joints[j].gamma[r];
    }
  Triplets gt;
  for_each_G_block_entry(m, data, [&](int r, int c, double x) {
    if (kept[r] >= 0) gt.emplace_back(kept[r], c, x);
  });
  const bool dense = structure == 0 || (structure < 0 && nv + nc <= kDenseSaddleMax);
  const int n = nv + nk;
  Vec rhs(n);
  rhs << Q, gamma;
  Triplets kt = mass_triplets(m);
  for (const auto& e : gt) {
    kt.emplace_back(nv + e.row(), e.col(), e.value());
    kt.emplace_back(e.col(), nv + e.row(), e.value());
  }
  Vec x;
  if (dense) {
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n, n);
    for (const auto& e : kt) K(e.row(), e.col()) += e.value();
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(K);
    if (!(lu.matrixLU().diagonal().array() == 0.0).any()) x = lu.solve(rhs);  // else exactly singular
  } else {
    Eigen::SparseMatrix<double> K(n, n);
    K.setFromTriplets(kt.begin(), kt.end());
    Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> lu(K);
    if (lu.info() == Eigen::Success) x = lu.solve(rhs);
  }
  Vec a, y;
  if (x.size() == n && x.allFinite()) {
    a = x.head(nv);
    y = x.tail(nk);
  } else {  // exactly singular
    Eigen::SparseMatrix<double> G(nk, nv);
    G.setFromTriplets(gt.begin(), gt.end());
    least_squares(m, G, Q, gamma, dense, a, y);
  }
  std::copy(a.data(), a.data() + nv, a_out);
  for (int r = 0; r < nc; ++r) lam_out[r] = kept[r] < 0 ? 0.0 : y[kept[r]];
}

}  // namespace twinbody
