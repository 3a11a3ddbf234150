// The FE stepper's state as doubles and back (explicit.hpp: snapshot, restore), for runs that
// resume from a file: every member that stepping changes, bit for bit. Layout: a header (magic,
// version, the sizes it was made for), the scalars, the per-row penalties, the follow masses, the
// springs' previous free lengths, then the body records as raw doubles (ExBody and ExBody3 hold
// only doubles). Scratch (frames in d_, temporaries) and what the configuration fixes (the
// model, set_penalty's rows, the limits) are not part of it.
#include <cstring>
#include <stdexcept>

#include "twinbody/explicit_stepper.hpp"

namespace twinbody {

namespace {
constexpr double kMagic = 20261217.0;  // a snapshot of this layout
constexpr double kVersion = 2.0;  // 2: the motions' anchor power
static_assert(sizeof(ExBody) % sizeof(double) == 0, "ExBody must hold only doubles");
static_assert(sizeof(ExBody3) % sizeof(double) == 0, "ExBody3 must hold only doubles");

template <class T>
void put_raw(std::vector<double>& out, const std::vector<T>& v) {
  const size_t k = v.size() * sizeof(T) / sizeof(double);
  const size_t at = out.size();
  out.resize(at + k);
  if (k) std::memcpy(out.data() + at, v.data(), k * sizeof(double));
}

struct Reader {
  const double* p;
  size_t n, at = 0;
  double next() {
    if (at >= n) throw std::invalid_argument("stepper state: the snapshot is too short");
    return p[at++];
  }
  void take(std::vector<double>& v) {
    for (double& x : v) x = next();
  }
  template <class T>
  void raw(std::vector<T>& v) {
    const size_t k = v.size() * sizeof(T) / sizeof(double);
    if (at + k > n) throw std::invalid_argument("stepper state: the snapshot is too short");
    if (k) std::memcpy(static_cast<void*>(v.data()), p + at, k * sizeof(double));
    at += k;
  }
};
}  // namespace

template <class Kind>
std::vector<double> FeStepper<Kind>::snapshot() const {
  const double nb = double(b_.size());  // the layout of version 2: planar, spatial body counts
  std::vector<double> s = {kMagic,
                           kVersion,
                           double(m_.nq),
                           double(m_.nc),
                           double(m_.joints.size()),
                           double(springs_.size()),
                           Kind::kDim == 2 ? nb : 0.0,
                           Kind::kDim == 3 ? nb : 0.0,
                           double(m_ref_.size()),
                           t0_,
                           dt_,
                           double(n_),
                           work_,
                           diss_,
                           e_ref_,
                           e_scale_,
                           v_grav0_,
                           e_peak_,
                           double(static_cast<int>(status_)),
                           double(fail_joint_),
                           fail_value_,
                           double(sep_flag_),
                           sep_val_,
                           anchor_power_};
  s.insert(s.end(), kp_.begin(), kp_.end());
  s.insert(s.end(), cp_.begin(), cp_.end());
  s.insert(s.end(), m_ref_.begin(), m_ref_.end());
  s.insert(s.end(), m_now_.begin(), m_now_.end());
  for (const ExSpring& sp : springs_) s.push_back(sp.L0_prev);
  put_raw(s, b_);
  return s;
}

template <class Kind>
void FeStepper<Kind>::restore(const double* p, size_t n) {
  Reader r{p, n};
  if (r.next() != kMagic || r.next() != kVersion)
    throw std::invalid_argument("stepper state: not a snapshot of this version");
  const double sizes[] = {double(m_.nq), double(m_.nc), double(m_.joints.size()), double(springs_.size()),
                          Kind::kDim == 2 ? double(b_.size()) : 0.0, Kind::kDim == 3 ? double(b_.size()) : 0.0,
                          double(m_ref_.size())};
  for (double want : sizes)
    if (r.next() != want)
      throw std::invalid_argument("stepper state: the snapshot was made for another model or follow setting");
  t0_ = r.next();
  dt_ = r.next();
  n_ = static_cast<long>(r.next());
  work_ = r.next();
  diss_ = r.next();
  e_ref_ = r.next();
  e_scale_ = r.next();
  v_grav0_ = r.next();
  e_peak_ = r.next();
  status_ = static_cast<ExStatus>(static_cast<int>(r.next()));
  fail_joint_ = static_cast<int>(r.next());
  fail_value_ = r.next();
  sep_flag_ = static_cast<int>(r.next());
  sep_val_ = r.next();
  anchor_power_ = r.next();
  r.take(kp_);
  r.take(cp_);
  r.take(m_ref_);
  r.take(m_now_);
  for (ExSpring& sp : springs_) sp.L0_prev = r.next();
  r.raw(b_);
  if (r.at != n) throw std::invalid_argument("stepper state: the snapshot is too long");
  push_penalty();
  rec_n_ = -1;
  laws_.rewind();  // a cursor cache: values depend on t alone
  laws_.set_mode(KickLaws::Mode::Kick);
}

#define TB_FE_STATE(K)                                 \
  template std::vector<double> FeStepper<K>::snapshot() const; \
  template void FeStepper<K>::restore(const double*, size_t);
TWINBODY_FE_KINDS(TB_FE_STATE)
#undef TB_FE_STATE

}  // namespace twinbody
