// Bindings of the model and the MBD path's DAE: thin wrappers, no physics.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <memory>
#include <optional>
#include <stdexcept>

#include "twinbody/dae_system.hpp"
#include "twinbody/joint_list.hpp"
#include "twinbody/linsol_eigen.hpp"
#include "twinbody/outputs.hpp"

namespace py = pybind11;
using namespace twinbody;

namespace {

using DArr = py::array_t<double, py::array::c_style | py::array::forcecast>;

// n stored rows of `width` doubles (DaeSystem.outputs' q, v, lam, inputs): read in place when each
// row's entries are contiguous doubles, whatever the row stride (the MBD path's q, v and lambda
// are column ranges of its rows of y: no copy), else copied once; `keep` holds the array read
struct RowsArg {
  py::array keep;
  RowsIn rows;
};

RowsArg rows_arg(py::array a, py::ssize_t n, py::ssize_t width, const char* what) {
  constexpr auto w = static_cast<py::ssize_t>(sizeof(double));
  const bool in_place = a.dtype().is(py::dtype::of<double>()) && a.ndim() == 2 &&
                        (a.shape(1) <= 1 || a.strides(1) == w) && a.strides(0) >= 0 && a.strides(0) % w == 0;
  if (!in_place) {
    auto c = DArr::ensure(a);
    if (!c) throw py::error_already_set();
    a = std::move(c);
  }
  if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != width)
    throw std::invalid_argument(std::string("outputs: ") + what + " must be (n, " + std::to_string(width) +
                                ") for n output times");
  return {a, RowsIn{static_cast<const double*>(a.data()), static_cast<long>(a.strides(0) / w)}};
}

template <class T, size_t N>
std::array<T, N> arr(const T (&a)[N]) {  // a C array member as a tuple
  std::array<T, N> out;
  std::copy(a, a + N, out.begin());
  return out;
}

// the Model's builder (model.hpp), one call to one member, and its elements read back (read-only)
void bind_model(py::module_& m) {
  py::dict sizes;  // (nq, nv) by "kind/dimension" (model.hpp body_size)
  auto size = [](BodyKind k, int dim) {
    int nq, nv;
    body_size(k, dim, nq, nv);
    return py::make_tuple(nq, nv);
  };
  sizes["rigid/2"] = size(BodyKind::Planar, 2);
  sizes["rigid/3"] = size(BodyKind::Spatial, 3);
  sizes["particle/2"] = size(BodyKind::Particle, 2);
  sizes["particle/3"] = size(BodyKind::Particle, 3);
  m.attr("body_sizes") = sizes;
  py::class_<Body>(m, "Body")
      .def_readonly("name", &Body::name)
      .def_property_readonly("particle", [](const Body& b) { return !b.rigid(); })
      .def_readonly("mass", &Body::mass)
      .def_readonly("inertia", &Body::inertia)
      .def_readonly("inertia3", &Body::inertia3)
      .def_readonly("iq", &Body::iq)
      .def_readonly("nq", &Body::nq)
      .def_readonly("iv", &Body::iv)
      .def_readonly("nv", &Body::nv);
  py::class_<JointDef>(m, "JointDef")
      .def_readonly("name", &JointDef::name)
      .def_readonly("type", &JointDef::type)
      .def_property_readonly("body", [](const JointDef& j) { return arr(j.body); })
      .def_property_readonly("s", [](const JointDef& j) { return arr(j.s); })
      .def_property_readonly("par", [](const JointDef& j) { return arr(j.par); })
      .def_readonly("row", &JointDef::row)
      .def_readonly("rows", &JointDef::rows);
  py::class_<Spring>(m, "Spring")
      .def_readonly("name", &Spring::name)
      .def_property_readonly("body", [](const Spring& s) { return arr(s.body); })
      .def_property_readonly("s", [](const Spring& s) { return arr(s.s); })
      .def_readonly("k", &Spring::k)
      .def_readonly("c", &Spring::c)
      .def_readonly("L0", &Spring::L0)
      .def_readonly("length_law", &Spring::length_law)
      .def_readonly("law", &Spring::law);
  py::class_<PointForce>(m, "PointForce")
      .def_readonly("name", &PointForce::name)
      .def_readonly("body", &PointForce::body)
      .def_readonly("s", &PointForce::s)
      .def_property_readonly("law", [](const PointForce& f) { return arr(f.law); });
  py::class_<Model>(m, "Model")
      .def(py::init<int, const Arr3&>(), py::arg("dim"), py::arg("gravity"))
      .def("add_input", &Model::add_input, py::arg("value"))
      .def("add_probe", &Model::add_probe, py::arg("kind"), py::arg("index"), py::arg("comp"))
      .def("add_law", &Model::add_law, py::arg("seg_t0"), py::arg("seg_begin"), py::arg("op"), py::arg("arg"),
           py::arg("vars"))
      .def("add_body", &Model::add_body, py::arg("name"), py::arg("particle"), py::arg("mass"), py::arg("inertia"),
           py::arg("inertia3"))
      .def("add_joint", &Model::add_joint, py::arg("name"), py::arg("type"), py::arg("body0"), py::arg("body1"),
           py::arg("s0"), py::arg("s1"), py::arg("par"))
      .def("set_joint_axes", &Model::set_joint_axes, py::arg("joint"), py::arg("u0"), py::arg("u1"), py::arg("n0"),
           py::arg("n1"), py::arg("m1"))
      .def("add_spring", &Model::add_spring, py::arg("name"), py::arg("body0"), py::arg("body1"), py::arg("s0"),
           py::arg("s1"), py::arg("k"), py::arg("c"), py::arg("L0"), py::arg("length_law"), py::arg("law"))
      .def("add_torque", &Model::add_torque, py::arg("name"), py::arg("body"), py::arg("reaction"), py::arg("law"),
           py::arg("axis"))
      .def("add_force", &Model::add_force, py::arg("name"), py::arg("body"), py::arg("s"), py::arg("laws"))
      .def("add_actuator", &Model::add_actuator, py::arg("name"), py::arg("joint"), py::arg("kind"), py::arg("law"))
      .def("finalize", &Model::finalize)
      .def("__eq__", [](const Model& a, const Model& b) { return a == b; }, py::is_operator())
      .def("body_layout", &Model::body_layout)
      .def("joint_rows", &Model::joint_rows)
      .def_readonly("finalized", &Model::finalized)
      .def_readonly("dim", &Model::dim)
      .def_readonly("gravity", &Model::gravity)
      .def_readonly("inputs", &Model::input0)
      .def_readonly("nq", &Model::nq)
      .def_readonly("nv", &Model::nv)
      .def_readonly("nc", &Model::nc)
      .def_property_readonly("nprobes", [](const Model& m) { return m.probes.size(); })
      .def_readonly("bodies", &Model::bodies)
      .def_readonly("joints", &Model::joints)
      .def_readonly("springs", &Model::springs)
      .def_readonly("forces", &Model::forces);
}

}  // namespace

namespace {

const double* rd(const py::array& a) { return static_cast<const double*>(a.data()); }
double* wr(py::array& a) { return static_cast<double*>(a.mutable_data()); }

// (q, v, t) => one per-row quantity of every joint (C, G v + C_t or gamma) as an array of nc
py::array_t<double> row_values(DaeSystem& s, const double* q, const double* v, double t,
                               double (JointEval::*field)[kMaxJointRows]) {
  update_frames(s.model, s.data, q, v);
  eval_joints(s.model, s.data, t);
  py::array_t<double> out(s.model.nc);
  joint_row_values(s.model, s.data, field, out.mutable_data());
  return out;
}

}  // namespace

void bind_system(py::module_& m) {
  bind_model(m);
  py::dict types;
#define TB_JOINT_TYPE(id, T, kw, dim) types[py::str(std::string(kw) + "/" + std::to_string(dim))] = py::make_tuple(id, joints::T::kRows);
  TWINBODY_JOINT_TYPES(TB_JOINT_TYPE)
#undef TB_JOINT_TYPE
  m.attr("joint_types") = types;
  // every joint type's description (joint_list.hpp, joints/meta.hpp), by "keyword/dimension"
  py::dict infos;
  auto words = [](const char* list, std::vector<std::string> before = {}) {  // as a tuple
    const std::vector<std::string> w = meta_words(list);
    before.insert(before.end(), w.begin(), w.end());
    return py::tuple(py::cast(before));
  };
  for (const JointInfo& ji : joint_infos()) {
    py::dict d;
    d["id"] = ji.id;
    d["dim"] = ji.dim;
    d["rows"] = ji.rows;
    d["point_rows"] = ji.point_rows;
    d["rot_rows"] = ji.rot_rows;
    d["motion"] = ji.motion;
    d["required"] = words(ji.meta.required, {"point1", "point2"});
    d["optional"] = words(ji.meta.optional);
    py::list coords;
    for (int k = 0; k < 2; ++k)
      if (ji.meta.coordinates[k]) coords.append(py::make_tuple(ji.meta.coordinates[k], ji.meta.slot[k]));
    d["coordinates"] = py::tuple(coords);
    d["actuators"] = words(ji.meta.actuators);
    d["particles"] = ji.meta.particles;
    infos[py::str(std::string(ji.keyword) + "/" + std::to_string(ji.dim))] = d;
  }
  m.attr("joint_info") = infos;
  py::dict groups;  // DaeSystem.outputs(groups=...): the bits of outputs.hpp's OutputGroup
  groups["reactions"] = unsigned(kOutReactions);
  groups["actuators"] = unsigned(kOutActuators);
  groups["coordinates"] = unsigned(kOutCoordinates);
  groups["violations"] = unsigned(kOutViolations);
  groups["springs"] = unsigned(kOutSprings);
  groups["drives"] = unsigned(kOutDrives);
  groups["energy"] = unsigned(kOutEnergy);
  groups["power"] = unsigned(kOutPower);
  m.attr("OUTPUT_GROUPS") = groups;

  py::class_<DaeSystem>(m, "DaeSystem")
      .def(py::init([](const Model& model, int form, double alpha, double beta, const std::vector<int>& removed) {
             return std::make_unique<DaeSystem>(model.ready("DaeSystem"), static_cast<Formulation>(form), alpha, beta, removed);
           }),
           py::arg("model"),
           py::arg("formulation") = 0, py::arg("alpha") = 0.0, py::arg("beta") = 0.0,
           py::arg("removed_rows") = std::vector<int>{})
      .def_property_readonly("removed_rows", &DaeSystem::removed_rows)
      // the Newton matrix without the joints' second-order terms (DaeLayout::first_order); set it
      // before sparsity(): the pattern is that of the Jacobian written
      .def_property(
          "first_order_jacobian", [](const DaeSystem& s) { return s.layout.first_order; },
          [](DaeSystem& s, bool v) { s.layout.first_order = v; })
      .def_property_readonly("nnorm", [](const DaeSystem& s) { return s.model.nnorm; })
      .def_property_readonly("n", [](const DaeSystem& s) { return s.layout.n; })
      .def_property_readonly("nq", [](const DaeSystem& s) { return s.model.nq; })
      .def_property_readonly("nv", [](const DaeSystem& s) { return s.model.nv; })
      .def_property_readonly("nc", [](const DaeSystem& s) { return s.model.nc; })
      .def_property_readonly("layout",
                             [](const DaeSystem& s) {
                               py::dict d;
                               d["iq"] = s.layout.iq;
                               d["iv"] = s.layout.iv;
                               d["il"] = s.layout.il;
                               d["im"] = s.layout.im;
                               d["in"] = s.layout.in;
                               d["iw"] = s.layout.iw;
                               d["id"] = s.layout.id;
                               d["n"] = s.layout.n;
                               return d;
                             })
      // hot path: IDA's residual, written in place into res (no checks, no copies)
      .def("residual",
           [](DaeSystem& s, double t, const py::array& y, const py::array& yp, py::array& res) {
             s.residual(t, rd(y), rd(yp), wr(res));
           })
      .def("jacobian",
           [](DaeSystem& s, double t, const py::array& y, const py::array& yp, double cj, py::array& JJ) {
             double* J = wr(JJ);
             std::fill(J, J + static_cast<long>(s.layout.n) * s.layout.n, 0.0);
             DenseAcc acc{J, s.layout.n};
             s.jacobian(t, rd(y), rd(yp), cj, acc);
           })
      .def("jacobian_sparse",
           [](DaeSystem& s, double t, const py::array& y, const py::array& yp, double cj, py::array& data) {
             if (s.colptr.empty()) throw std::runtime_error("call sparsity() before jacobian_sparse()");
             double* D = wr(data);
             std::fill(D, D + s.rowind.size(), 0.0);
             SparseAcc acc{s.colptr.data(), s.rowind.data(), D};
             s.jacobian(t, rd(y), rd(yp), cj, acc);
           })
      // the Newton matrix J = dF/dy + cj dF/dy' at (t, y, y') solved for b by the reduced dense
      // solver of the native driver (linear_solver="eigen-schur"): (x, size of the reduced system,
      // whether it is factorized by the sparse LU)
      .def("reduced_solve",
           [](DaeSystem& s, double t, const py::array& y, const py::array& yp, double cj, const py::array& b) {
             const int n = s.layout.n;
             if (s.colptr.empty()) s.analyse_sparsity();
             std::vector<double> J(static_cast<size_t>(n) * n, 0.0);
             DenseColAcc acc{J.data(), n};
             s.jacobian(t, rd(y), rd(yp), cj, acc);
             py::array_t<double> x(n);
             bool sparse = false;
             const int r =
                 reduced_dense_solve(n, J.data(), s.kinematic_unknowns(), s.colptr, s.rowind, rd(b), wr(x), &sparse);
             if (r < 0) throw std::runtime_error("reduced_solve: the Newton matrix is singular");
             return py::make_tuple(x, r, sparse);
           })
      .def("sparsity",
           [](DaeSystem& s) {
             s.analyse_sparsity();
             return py::make_tuple(py::array_t<int>(s.colptr.size(), s.colptr.data()),
                                   py::array_t<int>(s.rowind.size(), s.rowind.data()));
           })
      // a pattern sparsity() gave for a system of the same model, formulation and rows (kept by
      // the compiled scene: analysing it again costs ~0.9 ms on the four-bar chain's 970 unknowns)
      .def(
          "set_sparsity",
          [](DaeSystem& s, py::array_t<int, py::array::c_style | py::array::forcecast> colptr,
             py::array_t<int, py::array::c_style | py::array::forcecast> rowind) {
            const bool flat = colptr.ndim() == 1 && rowind.ndim() == 1;  // else no pattern: length -1
            s.set_sparsity(colptr.data(), flat ? colptr.shape(0) : -1, rowind.data(), rowind.size());
          },
          py::arg("colptr"), py::arg("rowind"))
      .def("start_counter", [](DaeSystem& s, double t0) { s.counter.start(t0); })
      .def("settle_counter", [](DaeSystem& s, double t) { s.counter.settle(t); })
      .def("begin_run", &DaeSystem::begin_run,
           "another run on this system (ida.py's DriverPool): the state of a new one (counters, data, no minor)")
      .def_property_readonly("last_attempt_step", [](const DaeSystem& s) { return s.counter.last_step(); })
      .def_property_readonly("counts",
                             [](const DaeSystem& s) {
                               py::dict d;
                               d["steps"] = s.counter.steps;
                               d["failed_steps"] = s.counter.failures;
                               d["residual_evals"] = s.counter.residuals;
                               d["jacobian_evals"] = s.counter.jacobians;
                               return d;
                             })
      // not hot: kernels for set-up and analysis, with checks and fresh arrays
      .def("constraints",
           [](DaeSystem& s, DArr q, double t) { return row_values(s, q.data(), nullptr, t, &JointEval::C); },  // C(q, t)
           py::arg("q"), py::arg("t") = 0.0)
      .def(
          "constraint_rates",
          [](DaeSystem& s, DArr q, DArr v, double t) {  // dC/dt = G v + C_t (motions: G v - L'(t))
            return row_values(s, q.data(), v.data(), t, &JointEval::Cd);
          },
          py::arg("q"), py::arg("v"), py::arg("t") = 0.0)
      .def(
          "set_minor",
          [](DaeSystem& s, const std::vector<int>& rows, const std::vector<int>& cols, bool bounded, bool deferring) {
            s.minor = std::make_unique<MinorSign>(s.model, rows, cols, bounded, deferring);
          },
          py::arg("rows"), py::arg("cols"), py::arg("bounded") = true, py::arg("deferring") = true,
          "the square minor G[rows, cols] whose determinant minor() evaluates (bounded: minor_push may certify "
          "outputs; deferring: the native driver may defer outputs inside an IDA step, MinorSign::push)")
      .def("minor",
           [](DaeSystem& s, DArr q) {
             if (!s.minor) throw std::invalid_argument("minor: call set_minor(rows, cols) first");
             if (q.ndim() != 1 || q.shape(0) != s.model.nq)
               throw std::invalid_argument("q must be a 1-D array of length " + std::to_string(s.model.nq));
             return s.minor->eval(q.data());  // (sign, log |det|)
           })
      .def("minor_restart",
           [](DaeSystem& s, double t, DArr q) {
             if (!s.minor) throw std::invalid_argument("minor_restart: call set_minor(rows, cols) first");
             if (q.ndim() != 1 || q.shape(0) != s.model.nq)
               throw std::invalid_argument("q must be a 1-D array of length " + std::to_string(s.model.nq));
             s.minor->restart(t, q.data());
             return s.minor->history().back()->sign;  // of the minor at q (restart evaluated it)
           })
      .def(
          "minor_push",
          [](DaeSystem& s, double t, DArr y, int offset, double depth) {
            if (!s.minor) throw std::invalid_argument("minor_push: call set_minor(rows, cols) first");
            if (y.ndim() != 1 || offset < 0 || y.shape(0) < offset + s.model.nq)
              throw std::invalid_argument("y must hold q at the offset");
            return s.minor->push(t, y.data() + offset, depth);
          },
          "after an output: 0, or 1 (sign change) / 2 (dip) for a candidate singular passage")
      .def("minor_counts",
           [](const DaeSystem& s) {  // (outputs evaluated exactly, certified by the bound, deferred)
             return s.minor ? py::make_tuple(s.minor->exact_evaluations(), s.minor->certified_outputs(),
                                             s.minor->deferred_outputs())
                            : py::make_tuple(0L, 0L, 0L);
           })
      .def("minor_history",
           [](const DaeSystem& s) {
             py::list out;
             if (!s.minor) return out;
             for (const auto* e : s.minor->history())
               out.append(py::make_tuple(e->t, py::array_t<double>(e->q.size(), e->q.data()), e->sign, e->logdet));
             return out;
           })
      .def("constraint_jacobian",
           [](DaeSystem& s, DArr q) {
             py::array_t<double> G({s.model.nc, s.model.nv});
             constraint_jacobian_dense(s.model, s.data, q.data(), G.mutable_data());
             return G;
           })
      .def("constraint_jacobian_coo",
           [](DaeSystem& s, DArr q) {  // the nonzeros of constraint_jacobian(q) as (rows, cols, values)
             if (q.ndim() != 1 || q.shape(0) != s.model.nq)
               throw std::invalid_argument("q must be a 1-D array of length " + std::to_string(s.model.nq));
             std::vector<int> rows, cols;
             std::vector<double> vals;
             constraint_jacobian_coo(s.model, s.data, q.data(), rows, cols, vals);
             return py::make_tuple(py::array_t<int>(rows.size(), rows.data()), py::array_t<int>(cols.size(), cols.data()),
                                   py::array_t<double>(vals.size(), vals.data()));
           })
      .def("gamma",
           [](DaeSystem& s, DArr q, DArr v, double t) {  // G a = gamma on the constraint manifold (motions: + L''(t))
             return row_values(s, q.data(), v.data(), t, &JointEval::gamma);
           },
           py::arg("q"), py::arg("v"), py::arg("t") = 0.0)
      .def(
          "set_input",
          [](DaeSystem& s, int k, double value) {
            if (k < 0 || k >= static_cast<int>(s.data.input.size()))
              throw std::invalid_argument("input index out of range");
            s.data.input[k] = value;
          },
          py::arg("k"), py::arg("value"), "Input k := value (held: restart IDA after a change).")
      .def("applied_forces",
           [](DaeSystem& s, double t, DArr q, DArr v) {
             update_frames(s.model, s.data, q.data(), v.data());
             eval_forces(s.model, s.data, t);
             py::array_t<double> Q(s.model.nv);
             std::copy(s.data.Q.data(), s.data.Q.data() + s.model.nv, Q.mutable_data());
             return py::make_tuple(Q, s.data.power, s.data.dissipation);
           })
      .def(
          "pack",
          [](DaeSystem& s, double t, DArr q, DArr v, DArr a, DArr lam, std::optional<DArr> energy) {
            const Model& m = s.model;
            if (q.size() != m.nq || v.size() != m.nv || a.size() != m.nv || lam.size() != m.nc ||
                (energy && energy->size() != s.layout.n))
              throw std::invalid_argument("pack: q, v, a, lambda of " + std::to_string(m.nq) + ", " +
                                          std::to_string(m.nv) + ", " + std::to_string(m.nv) + ", " +
                                          std::to_string(m.nc) + " entries, energy a y of " +
                                          std::to_string(s.layout.n));
            py::array_t<double> y(s.layout.n), yp(s.layout.n);
            s.pack(t, q.data(), v.data(), a.data(), lam.data(), energy ? energy->data() : nullptr, y.mutable_data(),
                   yp.mutable_data());
            return py::make_tuple(y, yp);
          },
          py::arg("t"), py::arg("q"), py::arg("v"), py::arg("a"), py::arg("lam"), py::arg("energy") = py::none(),
          "IDA's (y, y') at a state (DaeSystem::pack): the integrals carried over from energy (a y)")
      .def(
          "restart_vectors",
          [](DaeSystem& s, double t, DArr y_last) {
            if (y_last.size() != s.layout.n) throw std::invalid_argument("restart_vectors: y_last of length n");
            py::array_t<double> y(s.layout.n), yp(s.layout.n);
            s.restart_vectors(t, y_last.data(), y.mutable_data(), yp.mutable_data());
            return py::make_tuple(y, yp);
          },
          py::arg("t"), py::arg("y_last"),
          "(y, y') of a restart at a drive law's jump: pack() with the consistent a, lambda at y_last's (q, v)")
      .def("mass", [](const DaeSystem& s) { return py::array_t<double>(s.model.nv, s.model.mass.data()); })
      .def(
          "accelerations",
          [](DaeSystem& s, double t, DArr q, DArr v, std::optional<bool> sparse) {
            if (q.ndim() != 1 || q.shape(0) != s.model.nq || v.ndim() != 1 || v.shape(0) != s.model.nv)
              throw std::invalid_argument("accelerations: q must have " + std::to_string(s.model.nq) + " and v " +
                                          std::to_string(s.model.nv) + " entries");
            py::array_t<double> a(s.model.nv), lam(s.model.nc);
            s.accelerations(t, q.data(), v.data(), a.mutable_data(), lam.mutable_data(), sparse ? int(*sparse) : -1);
            return py::make_tuple(a, lam);
          },
          py::arg("t"), py::arg("q"), py::arg("v"), py::arg("sparse") = py::none(),
          "(a, lambda) solving [M G^T; G 0][a; lambda] = [Q; gamma] at (t, q, v) over the kept rows (removed rows: "
          "lambda = 0; least squares where singular); sparse: the sparse LU (True), the dense one (False), by size (None)")
      .def("mass_matrix",
           [](DaeSystem& s) {
             py::array_t<double> M({s.model.nv, s.model.nv});
             mass_matrix(s.model, M.mutable_data());
             return M;
           })
      .def("qdot",
           [](DaeSystem& s, DArr q, DArr v) {  // N(q) v
             if (q.size() != s.model.nq || v.size() != s.model.nv)
               throw std::invalid_argument("qdot: q must have " + std::to_string(s.model.nq) + " and v " +
                                           std::to_string(s.model.nv) + " entries");
             py::array_t<double> out(s.model.nq);
             coordinate_rates(s.model, q.data(), v.data(), out.mutable_data());
             return out;
           })
      .def("outputs",
           [](DaeSystem& s, DArr t, py::array Q, py::array V, py::array L, unsigned groups,
              std::optional<py::array> inputs) {
             const auto n = t.shape(0);
             const auto ni = static_cast<py::ssize_t>(s.data.input.size());
             const RowsArg q = rows_arg(Q, n, s.model.nq, "q"), v = rows_arg(V, n, s.model.nv, "v"),
                           lam = rows_arg(L, n, s.model.nc, "lam");
             const RowsArg in = inputs ? rows_arg(*inputs, n, ni, "inputs (number of inputs)") : RowsArg{};
             const auto nj = static_cast<py::ssize_t>(s.model.scene_joints());
             const auto ns = static_cast<py::ssize_t>(s.model.springs.size());
             const auto nd = static_cast<py::ssize_t>(s.model.torques.size() + s.model.actuators.size() + s.model.nmotions);
             const py::ssize_t dim = s.model.dim, nt = dim == 3 ? 3 : 1;
             groups &= kOutAll;
             py::dict d;
             // the arrays of the groups asked for, and a row of pointers into them
             auto make = [&](unsigned bit, const char* key, std::vector<py::ssize_t> shape) -> double* {
               if (!(groups & bit)) return nullptr;
               shape.insert(shape.begin(), n);
               py::array_t<double> a(shape);
               d[key] = a;
               return a.mutable_data();
             };
             double* rf = make(kOutReactions, "reaction_force", {nj, dim});
             double* rt = make(kOutReactions, "reaction_torque", {nj, nt});
             double* af = make(kOutActuators, "actuator_force", {nj, dim});
             double* at = make(kOutActuators, "actuator_torque", {nj, nt});
             double* co = make(kOutCoordinates, "coordinates", {nj, 4});
             double* vi = make(kOutViolations, "violation", {nj});
             double* vv = make(kOutViolations, "velocity_violation", {nj});
             double* sp = make(kOutSprings, "spring", {ns, 4});
             double* dr = make(kOutDrives, "drive", {nd});
             double* dp = make(kOutDrives, "drive_power", {nd});
             double* en = make(kOutEnergy, "energy", {2});
             double* pw = make(kOutPower, "power", {2});
             const OutputArrays out{rf, rt, af, at, co, vi, vv, sp, dr, dp, en, pw};
             // (the GIL stays held: s.data is this system's scratch)
             eval_output_rows(s.model, s.data, n, t.data(), q.rows, v.rows, lam.rows, in.rows, out, groups);
             return d;
           },
           py::arg("t"), py::arg("q"), py::arg("v"), py::arg("lam"), py::arg("groups") = unsigned(kOutAll),
           py::arg("inputs") = py::none(),
           "derived outputs at stored states (outputs.hpp): the groups of the mask ``groups`` (OUTPUT_GROUPS); "
           "inputs (n, number of inputs): the inputs held at each row (default: as set now)");
}
