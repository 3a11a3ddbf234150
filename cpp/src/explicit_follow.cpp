// The FE path's penalties that follow the effective masses (explicit.hpp, "Penalties that follow
// the effective masses"): per joint m_eff and I_eff at the stepper's state, kp and cp scaled, the
// penalty energy the change moves booked as dissipated.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "twinbody/explicit_stepper.hpp"
#include "twinbody/joints/prismatic2d.hpp"

namespace twinbody {

namespace {
// largest eigenvalue of a symmetric n x n block (n <= 3 exactly; larger: the Gershgorin bound,
// an upper bound, so that the effective mass is a lower bound)
double lambda_max(const double* W, int n, int ld) {
  if (n <= 0) return 0.0;
  if (n == 1) return W[0];
  if (n <= 3) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    for (int r = 0; r < n; ++r)
      for (int c = 0; c < n; ++c) A(r, c) = 0.5 * (W[r * ld + c] + W[c * ld + r]);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(A, Eigen::EigenvaluesOnly);
    return es.eigenvalues().maxCoeff();
  }
  double g = 0.0;
  for (int r = 0; r < n; ++r) {
    double s = 0.0;
    for (int c = 0; c < n; ++c) s += std::abs(W[r * ld + c]);
    g = std::max(g, s);
  }
  return g;
}
}  // namespace

// (stepper state) => the core's frames (positions, rotations; velocities v_{n-1/2}), so that
// eval_joints() sees the stepper's bodies
template <class Kind>
void FeStepper<Kind>::sync_frames() {
  for (int i = 0; i < ground_; ++i) Kind::sync_frame(b_[i], d_, pr_, i, false);
}

// (planar stepper state) => d.probe at q_n and the predicted full-step velocities v~_n (the
// physical dampers' ones, explicit.hpp), for the drive laws that read the state
void PlanarKind::probes(const Model& m, Data& d, const ExBody* b, int ground, const Principal&) {
  auto slot = [b, ground](int k) -> const ExBody& { return b[k == kGround ? ground : k]; };
  for (size_t i = 0; i < m.probes.size(); ++i) {
    const Probe& p = m.probes[i];
    double x = 0.0;
    switch (p.kind) {
      case ProbeKind::BodyQ: {
        const ExBody& B = b[p.index];
        x = p.comp == 0 ? B.x : p.comp == 1 ? B.y : B.th;
        break;
      }
      case ProbeKind::BodyV: {
        const ExBody& B = b[p.index];
        x = p.comp == 0 ? B.pvx : p.comp == 1 ? B.pvy : B.pw;
        break;
      }
      case ProbeKind::JointQ:
      case ProbeKind::JointQd: {  // as eval_probes: planar revolute theta1 - theta0, w1 - w0; prismatic u . d
        const JointDef& def = m.joints[p.index];
        const ExBody &A = slot(def.body[0]), &C = slot(def.body[1]);
        if (p.comp == 1) {
          x = p.kind == ProbeKind::JointQ ? C.th - A.th : C.pw - A.pw;
          break;
        }
        auto frame = [](const ExBody& B) {  // at q_n and the predicted v~_n
          BodyFrame f;
          f.r = Vec2(B.x, B.y);
          f.c = B.c;
          f.s = B.s;
          f.v = Vec2(B.pvx, B.pvy);
          f.w = B.pw;
          return f;
        };
        double c, cd;
        joints::planar_translation(def, frame(A), frame(C), c, cd);
        x = p.kind == ProbeKind::JointQ ? c : cd;
        break;
      }
      case ProbeKind::Input: x = d.input[p.index]; break;
    }
    d.probe[i] = x;
  }
}

// (stepper state) => per joint m_eff = 1 / lambda_max(W_tt), I_eff = 1 / lambda_max(W_rr) (0: none);
// leaves d_.joints evaluated at the current state
template <class Kind>
void FeStepper<Kind>::group_masses(double* mt, double* mr) {
  sync_frames();
  eval_joints(m_, d_, time());  // G, and C at the current time for follow_masses()
  for (size_t j = 0; j < m_.joints.size(); ++j) {
    const JointDef& def = m_.joints[j];
    const JointEval& e = d_.joints[j];
    double W[kMaxJointRows * kMaxJointRows] = {};
    for (int k = 0; k < 2; ++k) {
      if (def.body[k] == kGround) continue;
      const JointBlock& G = e.G[k];
      for (int r = 0; r < def.rows; ++r)
        for (int s = 0; s < def.rows; ++s) W[r * kMaxJointRows + s] += Kind::inv_mass(m_, pr_, def.body[k], G, r, s);
    }
    const int nt = def.rows - nrot_[j];
    const double lt = lambda_max(W, nt, kMaxJointRows);
    const double lr = lambda_max(W + nt * kMaxJointRows + nt, nrot_[j], kMaxJointRows);
    mt[j] = lt > 0.0 ? 1.0 / lt : 0.0;
    mr[j] = lr > 0.0 ? 1.0 / lr : 0.0;
  }
}

// kp, cp of every row group scaled by min(1, m_eff(q) / (tau m_eff(q0))); F_n again; the penalty
// energy that changes booked as dissipated
template <class Kind>
void FeStepper<Kind>::follow_masses() {
  const size_t nj = m_.joints.size();
  group_masses(m_now_.data(), m_now_.data() + nj);
  double dV = 0.0;
  for (size_t j = 0; j < nj; ++j) {
    const JointDef& def = m_.joints[j];
    const int nt = def.rows - nrot_[j];
    for (int r = 0; r < def.rows; ++r) {
      const int g = r < nt ? 0 : 1;
      const double ref = m_ref_[g * nj + j], now = m_now_[g * nj + j];
      if (!(ref > 0.0) || !(now > 0.0)) continue;
      const double ratio = std::min(1.0, now / (ref * follow_tau_));
      const int row = def.row + r;
      const double kp = kp_set_[row] * ratio;
      const double e = d_.joints[j].C[r] - off_[row];
      dV += 0.5 * (kp - kp_[row]) * e * e;
      kp_[row] = kp;
      cp_[row] = cp_set_[row] * ratio;
    }
  }
  push_penalty();
  diss_ -= dV;
  eval_forces<false>(time(), nullptr, nullptr, nullptr);
}

#define TB_FE_FOLLOW(K)                                  \
  template void FeStepper<K>::sync_frames();             \
  template void FeStepper<K>::group_masses(double*, double*); \
  template void FeStepper<K>::follow_masses();
TWINBODY_FE_KINDS(TB_FE_FOLLOW)
#undef TB_FE_FOLLOW

}  // namespace twinbody
