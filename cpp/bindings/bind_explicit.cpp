// Bindings of the FE path's stepper (explicit.hpp): thin wrappers, no physics. The stepping calls
// release the GIL, as MuJoCo's mj_step(m, d, nstep) does.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <string>

#include "twinbody/explicit.hpp"
#include "twinbody/explicit_checks.hpp"
#include "twinbody/explicit_rows.hpp"
#include "twinbody/explicit_run.hpp"

namespace py = pybind11;
using namespace twinbody;

namespace {

using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;
using LArr = py::array_t<long long, py::array::c_style | py::array::forcecast>;
using OutArr = py::array;  // written in place: checked to be C-contiguous, writeable float64 (no silent copy)

struct ExplicitSystem {
  Model model;
  Data data;  // for the set-up kernels (linearization, effective masses)
  std::unique_ptr<ExplicitStepper> stepper;  // of the model's body kind
  std::vector<int> sep_rows;  // ExRows::nt: each joint's translational rows
  explicit ExplicitSystem(const Model& m)
      : model(m.ready("ExplicitSystem")), data(model), stepper(make_explicit_stepper(model)),
        sep_rows(translational_rows(model)) {}

  void need(const py::array& a, py::ssize_t n, const char* what) const {
    if (a.ndim() != 1 || a.shape(0) != n)
      throw std::invalid_argument(std::string(what) + " must be a 1-D array of length " + std::to_string(n));
  }
  // per-row values (nc) from per-row or per-joint (nj: every row of a joint the same) arrays
  std::vector<double> rows(const DArr& a, const char* what) const {
    const auto nj = static_cast<py::ssize_t>(model.joints.size());
    if (a.ndim() != 1 || (a.shape(0) != model.nc && a.shape(0) != nj))
      throw std::invalid_argument(std::string(what) + " must be a 1-D array of length nc = " +
                                  std::to_string(model.nc) + " (per row) or nj = " + std::to_string(nj) +
                                  " (per joint)");
    if (a.shape(0) == model.nc) return std::vector<double>(a.data(), a.data() + model.nc);
    std::vector<double> out(model.nc);
    expand_joint_values(model, a.data(), out.data());
    return out;
  }
  void need2(const py::array& a, py::ssize_t n, py::ssize_t m, const char* what) const {
    if (a.ndim() != 2 || a.shape(0) < n || a.shape(1) != m || !a.dtype().is(py::dtype::of<double>()) ||
        !(a.flags() & py::array::c_style) || !a.writeable())
      throw std::invalid_argument(std::string(what) + " must be a C-contiguous array of at least " + std::to_string(n) +
                                  " x " + std::to_string(m) + " of float64");
  }
  // k output rows' arrays, checked (sep: one column per joint, at most nj)
  ExRows rows_out(py::ssize_t k, OutArr& Q, OutArr& V, OutArr& A, OutArr& L, OutArr& E, OutArr& T, OutArr& S) const {
    need2(Q, k, model.nq, "q");
    need2(V, k, model.nv, "v");
    need2(A, k, model.nv, "a");
    need2(L, k, model.nc, "lam");
    need2(E, k, model.nc, "e");
    need2(T, k, kTotalsWidth, "totals");
    if (S.ndim() != 2 || S.shape(1) > static_cast<py::ssize_t>(model.joints.size()))
      throw std::invalid_argument("sep must be a 2-D array of at most nj = " + std::to_string(model.joints.size()) +
                                  " columns");
    need2(S, k, S.shape(1), "sep");
    const auto p = [](OutArr& x) { return static_cast<double*>(x.mutable_data()); };
    return {p(Q), p(V), p(A), p(L), p(E), p(T), p(S), static_cast<int>(S.shape(1)), sep_rows.data()};
  }
};

py::dict totals(const ExTotals& t) {
  py::dict d;
  d["work"] = t.work;
  d["dissipated"] = t.dissipated;
  d["penalty_energy"] = t.penalty_energy;
  d["kinetic"] = t.kinetic;
  d["potential"] = t.potential;
  d["reaction"] = t.reaction;
  return d;
}

py::tuple triplets(const Triplets& T, int n) {
  py::array_t<int> r(T.r.size(), T.r.data()), c(T.c.size(), T.c.data());
  py::array_t<double> v(T.v.size(), T.v.data());
  return py::make_tuple(r, c, v, n);
}

}  // namespace

void bind_explicit(py::module_& m) {
  m.attr("FE_TOTALS_WIDTH") = kTotalsWidth;  // the totals row's width (explicit_run.hpp)
  py::class_<ExplicitSystem>(m, "ExplicitSystem")
      .def(py::init<const Model&>(), py::arg("model"))
      .def_property_readonly("nq", [](const ExplicitSystem& s) { return s.model.nq; })
      .def_property_readonly("nv", [](const ExplicitSystem& s) { return s.model.nv; })
      .def_property_readonly("nc", [](const ExplicitSystem& s) { return s.model.nc; })
      .def_property_readonly("nj", [](const ExplicitSystem& s) { return s.model.joints.size(); })
      .def("mass", [](const ExplicitSystem& s) { return py::array_t<double>(s.model.nv, s.model.mass.data()); })
      // the mass matrix in velocity coordinates: its diagonal plus, for spatial bodies, the 3x3
      // inertia blocks as (first velocity index, block) pairs (off-diagonal inertia included)
      .def("inertia_blocks", [](const ExplicitSystem& s) { return py::cast(inertia_blocks(s.model)); })
      .def_property_readonly("dim", [](const ExplicitSystem& s) { return s.model.dim; })
      // per joint: (number of rows, leading point-coincidence rows, trailing rotational rows)
      .def("row_groups", [](const ExplicitSystem& s) { return py::cast(joint_row_groups(s.model)); })
      .def(
          "set_penalty",
          [](ExplicitSystem& s, DArr kp, DArr cp, DArr offset, bool generic) {
            const auto k = s.rows(kp, "kp"), c = s.rows(cp, "cp");
            s.need(offset, s.model.nc, "offset");
            s.stepper->set_penalty(k.data(), c.data(), offset.data(), generic);
          },
          py::arg("kp"), py::arg("cp"), py::arg("offset"), py::arg("generic") = false)
      .def("set_limits",
           [](ExplicitSystem& s, double sep, double growth, double floor, double angle, double diss, double efloor) {
             s.stepper->set_limits(sep, growth, floor, angle, diss, efloor);
           },
           py::arg("max_separation"), py::arg("energy_growth"), py::arg("direction_floor") = 0.0,
           py::arg("max_angle") = 1e300, py::arg("max_dissipation") = 1e300, py::arg("energy_floor") = 0.0)
      .def(
          "reset",
          [](ExplicitSystem& s, double t0, DArr q, DArr v, double dt) {
            s.need(q, s.model.nq, "q");
            s.need(v, s.model.nv, "v");
            s.stepper->reset(t0, q.data(), v.data(), dt);
          },
          py::arg("t0"), py::arg("q"), py::arg("v"), py::arg("dt"))
      .def(
          "advance", [](ExplicitSystem& s, long n) { return s.stepper->advance(n); },
          py::arg("nsteps"), py::call_guard<py::gil_scoped_release>())
      // hot path (explicit_run.hpp): advance steps[i] steps and record output row i, for i = 0..
      // (stops at a failure or after budget seconds); returns the number of rows written. Arrays are
      // checked before the GIL is released.
      .def(
          "run",
          [](ExplicitSystem& s, LArr steps, OutArr Q, OutArr V, OutArr A, OutArr L, OutArr E, OutArr T, OutArr S,
             double budget) {
            if (steps.ndim() != 1) throw std::invalid_argument("steps must be a 1-D integer array");
            const py::ssize_t k = steps.shape(0);
            const ExRows out = s.rows_out(k, Q, V, A, L, E, T, S);
            const long long* st = steps.data();
            py::gil_scoped_release release;
            return run_rows(*s.stepper, st, static_cast<long>(k), out, budget);
          },
          py::arg("steps"), py::arg("q"), py::arg("v"), py::arg("a"), py::arg("lam"), py::arg("e"), py::arg("totals"),
          py::arg("sep"), py::arg("budget") = 1e300)
      // row 0 of the arrays := the state now (explicit_run.hpp: record_row)
      .def("record_into",
           [](ExplicitSystem& s, OutArr Q, OutArr V, OutArr A, OutArr L, OutArr E, OutArr T, OutArr S) {
             record_row(*s.stepper, s.rows_out(1, Q, V, A, L, E, T, S), 0);
           },
           py::arg("q"), py::arg("v"), py::arg("a"), py::arg("lam"), py::arg("e"), py::arg("totals"), py::arg("sep"))
      .def("record",
           [](ExplicitSystem& s) {
             const auto& m = s.model;
             py::array_t<double> q(m.nq), v(m.nv), a(m.nv), l(m.nc), e(m.nc);
             const ExTotals t = s.stepper->record(q.mutable_data(), v.mutable_data(), a.mutable_data(), l.mutable_data(),
                                                 e.mutable_data());
             py::dict d = totals(t);
             d["t"] = s.stepper->time();
             d["q"] = q;
             d["v"] = v;
             d["a"] = a;
             d["lam"] = l;
             d["e"] = e;
             return d;
           })
      .def("set_input", [](ExplicitSystem& s, int k, double value) { s.stepper->set_input(k, value); },
           py::arg("k"), py::arg("value"), "Input k := value from the current step on (F_n again).")
      // the stepper's whole state (explicit.hpp: snapshot, restore): a resumed run continues bit for bit
      .def("snapshot",
           [](const ExplicitSystem& s) {
             const std::vector<double> v = s.stepper->snapshot();
             return py::array_t<double>(v.size(), v.data());
           })
      .def(
          "restore", [](ExplicitSystem& s, DArr state) { s.stepper->restore(state.data(), state.size()); },
          py::arg("state"))
      .def("set_follow", [](ExplicitSystem& s, bool follow, double threshold) { s.stepper->set_follow(follow, threshold); },
           py::arg("follow"), py::arg("threshold"))
      .def("penalty_in_use",
           [](const ExplicitSystem& s) {
             const auto &k = s.stepper->kp(), &c = s.stepper->cp();
             return py::make_tuple(py::array_t<double>(k.size(), k.data()), py::array_t<double>(c.size(), c.data()));
           })
      .def_property_readonly("time", [](const ExplicitSystem& s) { return s.stepper->time(); })
      .def_property_readonly("steps", [](const ExplicitSystem& s) { return s.stepper->step_count(); })
      .def_property_readonly("dt", [](const ExplicitSystem& s) { return s.stepper->dt(); })
      .def_property_readonly("status", [](const ExplicitSystem& s) { return static_cast<int>(s.stepper->status()); })
      .def_property_readonly("fail_joint", [](const ExplicitSystem& s) { return s.stepper->fail_joint(); })
      .def_property_readonly("fail_value", [](const ExplicitSystem& s) { return s.stepper->fail_value(); })
      .def("energy_balance", [](ExplicitSystem& s) { return s.stepper->energy_balance(); })
      // set-up kernels: linearized stiffness and damping, effective masses, joint rows and rates
      .def(
          "linearization",
          [](ExplicitSystem& s, double t, DArr q, DArr v, DArr kp, DArr cp, DArr offset) {
            const auto& m = s.model;
            s.need(q, m.nq, "q");
            s.need(v, m.nv, "v");
            const auto kr = s.rows(kp, "kp"), cr = s.rows(cp, "cp");
            s.need(offset, m.nc, "offset");
            Triplets K, C;
            penalty_linearization(m, s.data, t, q.data(), v.data(), kr.data(), cr.data(), offset.data(), K, C);
            return py::make_tuple(triplets(K, m.nv), triplets(C, m.nv));
          },
          py::arg("t"), py::arg("q"), py::arg("v"), py::arg("kp"), py::arg("cp"), py::arg("offset"))
      .def(
          "inverse_effective_masses",
          [](ExplicitSystem& s, DArr q) {
            s.need(q, s.model.nq, "q");
            std::vector<double> W, ws;
            inverse_effective_masses(s.model, s.data, q.data(), W, ws);
            return py::make_tuple(py::cast(joint_blocks(s.model, W)), py::array_t<double>(ws.size(), ws.data()));
          },
          py::arg("q"))
      .def(
          "joint_values",
          [](ExplicitSystem& s, DArr q, DArr v, double t) {
            const auto& m = s.model;
            s.need(q, m.nq, "q");
            s.need(v, m.nv, "v");
            update_frames(m, s.data, q.data(), v.data());
            eval_joints(m, s.data, t);
            py::array_t<double> C(m.nc), Cd(m.nc), Ld(m.springs.size());
            joint_row_values(m, s.data, &JointEval::C, C.mutable_data());
            joint_row_values(m, s.data, &JointEval::Cd, Cd.mutable_data());
            spring_rates(m, s.data, Ld.mutable_data());
            return py::make_tuple(C, Cd, Ld);
          },
          py::arg("q"), py::arg("v"), py::arg("t") = 0.0)
      .def(
          "spring_tangents",
          [](ExplicitSystem& s, DArr q, DArr v, double t) {  // df/dL, df/dLd per spring (forces/spring.hpp)
            const auto& m = s.model;
            s.need(q, m.nq, "q");
            s.need(v, m.nv, "v");
            update_frames(m, s.data, q.data(), v.data());
            py::array_t<double> kt(m.springs.size()), ct(m.springs.size());
            spring_tangents(m, s.data, t, kt.mutable_data(), ct.mutable_data());
            return py::make_tuple(kt, ct);
          },
          py::arg("q"), py::arg("v"), py::arg("t") = 0.0);
  m.def(
      "deflection_maxima",
      [](DArr sep, DArr e, double length, const std::vector<int>& rot, const std::vector<int>& first,
         const std::vector<int>& count, py::array_t<double> angles) {
        if (sep.ndim() != 2 || e.ndim() != 2 || sep.shape(0) != e.shape(0))
          throw std::invalid_argument("deflection_maxima: sep and e are n x nj and n x ne");
        const long n = static_cast<long>(sep.shape(0));
        const int nj = static_cast<int>(sep.shape(1)), ne = static_cast<int>(e.shape(1));
        if (rot.size() != first.size() || rot.size() != count.size() || angles.ndim() != 1 ||
            (angles.shape(0) > 1 && angles.strides(0) != sizeof(double)) || !angles.writeable())
          throw std::invalid_argument("deflection_maxima: rot, first, count alike; angles a writeable float64 vector");
        for (size_t a = 0; a < rot.size(); ++a)
          if (rot[a] < 0 || rot[a] >= nj || rot[a] >= angles.shape(0) || count[a] < 1 || first[a] < 0 ||
              first[a] + count[a] > ne)
            throw std::invalid_argument("deflection_maxima: a rotational joint's rows out of range");
        const auto r = deflection_maxima(sep.data(), e.data(), n, nj, ne, length, rot.data(), first.data(),
                                         count.data(), static_cast<int>(rot.size()), angles.mutable_data());
        return py::make_tuple(r.first, r.second);
      },
      py::arg("sep"), py::arg("e"), py::arg("length"), py::arg("rot"), py::arg("first"), py::arg("count"),
      py::arg("angles").noconvert(),
      "the FE accuracy check's deflection maxima over rows (explicit_checks.hpp): (the first largest ratio, "
      "its index row * nj + joint); angles (float64, contiguous, indexed by joint) takes each rotational "
      "joint's largest angle");
  m.def(
      "fe_output_rows",
      [](DArr vals, long i0, long i1, long nc, double t0, double h, DArr bps) {
        if (vals.ndim() != 1 || bps.ndim() != 1 || i0 < 0 || i1 < i0 || i1 > vals.shape(0) || nc < 0 ||
            nc > vals.shape(0) || !(h > 0.0))
          throw std::invalid_argument("fe_output_rows: vals and bps are vectors, 0 <= i0 <= i1 <= len(vals), "
                                      "0 <= nc <= len(vals), h > 0");
        py::array_t<long long> steps(i1 - i0);
        py::array_t<double> times(i1 - i0);
        const long n = fe_output_rows(vals.data(), i0, i1, nc, t0, h, bps.data(), static_cast<long>(bps.shape(0)),
                                      steps.mutable_data(), times.mutable_data());
        const py::slice rows(0, n, 1);
        return py::make_tuple(steps[rows], times[rows]);
      },
      py::arg("vals"), py::arg("i0"), py::arg("i1"), py::arg("nc"), py::arg("t0"), py::arg("h"), py::arg("bps"),
      "the FE output rows of requested times vals[i0:i1] (explicit_rows.hpp): (their distinct steps, the "
      "times they report, snapped to bps and then to vals[:nc])");
  m.def(
      "energy_maxima",
      [](DArr tot, double v0) {
        if (tot.ndim() != 2 || tot.shape(1) != kTotalsWidth || tot.shape(0) < 1)
          throw std::invalid_argument("energy_maxima: tot is n x " + std::to_string(kTotalsWidth) + ", n >= 1");
        const EnergyPeaks p = energy_maxima(tot.data(), static_cast<long>(tot.shape(0)), v0);
        return py::make_tuple(p.work, p.dissipated, p.kinetic, p.potential, p.reaction, p.penalty, p.penalty_row);
      },
      py::arg("tot"), py::arg("v0"),
      "the FE accuracy check's energy maxima over totals rows (explicit_checks.hpp): (max |W|, max |D|, max |K|, "
      "max |V - v0|, the largest reaction, the largest penalty energy, its row)");
}
