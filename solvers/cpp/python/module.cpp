// flipbench._core: the C++ solver for Python. Built from a plain config dict
// (harness/flipbench/cpp_solver.py makes it from a validated case) and the
// harness's (N, 3) float32 particles; views are zero-copy and read-only.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <mutex>
#include <string>
#include <vector>

#include "flipcore/solver.hpp"
#include "flipcore/version.hpp"

namespace nb = nanobind;
using namespace flipcore;

namespace {

// The GIL is released while the solver works, so two Python threads could enter
// one solver at once; the second is refused instead of racing on its state.
struct PySolver : Solver {
  using Solver::Solver;
  std::mutex busy;
};

class Exclusive {
 public:
  explicit Exclusive(PySolver& s) : lock_(s.busy, std::try_to_lock) {
    if (!lock_.owns_lock()) throw std::runtime_error("the solver is already running in another thread");
  }

 private:
  std::unique_lock<std::mutex> lock_;
};

[[noreturn]] void value_error(const std::string& message) { throw nb::value_error(message.c_str()); }

nb::object item(const nb::dict& d, const char* key, const std::string& where) {
  if (!d.contains(key)) value_error("config is missing '" + where + key + "'");
  return d[key];
}

template <typename T>
T get(const nb::dict& d, const char* key, const std::string& where = "") {
  nb::object value = item(d, key, where);
  T out;
  if (!nb::try_cast<T>(value, out)) value_error("config key '" + where + key + "' has the wrong type");
  return out;
}

nb::dict get_dict(const nb::dict& d, const char* key) { return get<nb::dict>(d, key); }

Vec3d get_vec3(const nb::dict& d, const char* key, const std::string& where = "") {
  std::vector<double> v = get<std::vector<double>>(d, key, where);
  if (v.size() != 3) value_error("config key '" + where + key + "' needs 3 numbers");
  return {v[0], v[1], v[2]};
}

SolveSettings get_solve(const nb::dict& d, const std::string& where) {
  SolveSettings s;
  s.tolerance = get<double>(d, "tolerance", where);
  s.max_iterations = get<int>(d, "max_iterations", where);
  s.preconditioner = parse_preconditioner(get<std::string>(d, "preconditioner", where));
  return s;
}

// A wall condition (`free_slip` | `no_slip`, or null for `inherited`) as a no-slip flag.
bool is_no_slip(const nb::object& value, bool inherited, const char* key) {
  if (value.is_none()) return inherited;
  std::string text;
  if (!nb::try_cast<std::string>(value, text)) value_error(std::string("config key '") + key + "' must be a string");
  if (text == "no_slip") return true;
  if (text != "free_slip")
    value_error("unknown wall condition '" + text + "' in '" + key + "' (allowed: free_slip, no_slip)");
  return false;
}

// The case's own sections (cpp_solver.case_config: the schema's key paths) plus the
// resolved `cells` and `h`; keys the core does not use are ignored.
Config config_from_dict(const nb::dict& d) {
  Config c;
  std::vector<int> cells = get<std::vector<int>>(d, "cells");
  if (cells.size() != 3) value_error("config key 'cells' needs 3 integers");
  c.cells = {cells[0], cells[1], cells[2]};
  c.h = get<double>(d, "h");
  const nb::dict boundary = get_dict(d, "boundary");
  const bool walls = is_no_slip(item(boundary, "walls", "boundary."), false, "boundary.walls");
  const bool front_back = is_no_slip(item(boundary, "front_back", "boundary."), walls, "boundary.front_back");
  c.no_slip_walls = {walls, walls, front_back};
  for (const nb::handle box : get<nb::list>(d, "obstacles")) {
    nb::dict b;
    if (!nb::try_cast<nb::dict>(box, b)) value_error("every obstacle must be a dict with 'min' and 'max'");
    c.obstacles.push_back({get_vec3(b, "min", "obstacles[]."), get_vec3(b, "max", "obstacles[]."),
                           is_no_slip(item(b, "walls", "obstacles[]."), walls, "obstacles[].walls")});
  }
  c.particles_per_cell = get<int>(d, "particles_per_cell");
  c.seed = get<std::uint64_t>(d, "seed");
  const nb::dict physics = get_dict(d, "physics");
  c.gravity = get_vec3(physics, "gravity", "physics.");
  c.density = get<double>(physics, "density", "physics.");
  c.viscosity = get<double>(physics, "viscosity", "physics.");
  c.gravity_on = c.pressure_on = c.density_correction_on = c.viscosity_on = false;
  for (const std::string& effect : get<std::vector<std::string>>(d, "effects")) {
    if (effect == "gravity") c.gravity_on = true;
    else if (effect == "pressure") c.pressure_on = true;
    else if (effect == "density_correction") c.density_correction_on = true;
    else if (effect == "viscosity") c.viscosity_on = true;
    else value_error("unknown effect '" + effect + "' (allowed: gravity, pressure, density_correction, viscosity)");
  }
  const nb::dict transfer = get_dict(d, "transfer");
  c.transfer = parse_transfer(get<std::string>(transfer, "scheme", "transfer."));
  c.flip_ratio = get<double>(transfer, "flip_ratio", "transfer.");
  c.advection = parse_advection(get<std::string>(d, "advection"));
  const nb::dict dc = get_dict(d, "density_correction");
  c.density_correction.mode = parse_density_mode(get<std::string>(dc, "mode", "density_correction."));
  c.density_correction.alpha = get<double>(dc, "alpha", "density_correction.");
  c.density_correction.beta = get<double>(dc, "beta", "density_correction.");
  c.density_correction.scope = parse_density_scope(get<std::string>(dc, "scope", "density_correction."));
  c.density_correction.margin = get<int>(dc, "margin", "density_correction.");
  c.density_correction.max_error = get<double>(dc, "max_error", "density_correction.");
  c.density_correction.sides = parse_density_sides(get<std::string>(dc, "sides", "density_correction."));
  const nb::object resample_above = item(dc, "resample_above", "density_correction.");
  c.density_correction.resample = !resample_above.is_none();
  if (c.density_correction.resample) c.density_correction.resample_above = get<double>(dc, "resample_above", "density_correction.");
  c.density_correction.passes = get<int>(dc, "passes", "density_correction.");
  c.density_correction.solve = get_solve(dc, "density_correction.");
  c.pressure = get_solve(get_dict(d, "pressure"), "pressure.");
  c.pressure_warm_start = get<bool>(get_dict(d, "pressure"), "warm_start", "pressure.");
  const nb::dict visc = get_dict(d, "viscosity_solver");
  c.viscosity_solve = get_solve(visc, "viscosity_solver.");
  c.viscosity_method = parse_viscosity_method(get<std::string>(visc, "method", "viscosity_solver."));
  const nb::dict time = get_dict(d, "time");
  c.time_end = get<double>(time, "end", "time.");
  c.cfl = get<double>(time, "cfl", "time.");
  c.dt_max = get<double>(time, "dt_max", "time.");
  c.dt_min = get<double>(time, "dt_min", "time.");
  c.output_every = get<double>(time, "output_every", "time.");
  return c;
}

const char* name_of(Preconditioner p) {
  return p == Preconditioner::mic0          ? "mic0"
         : p == Preconditioner::ic0         ? "ic0"
         : p == Preconditioner::mic0_blocks ? "mic0_blocks"
                                            : "none";
}

nb::dict solve_dict(const SolveSettings& s) {
  nb::dict d;
  d["tolerance"] = s.tolerance;
  d["max_iterations"] = s.max_iterations;
  d["preconditioner"] = name_of(s.preconditioner);
  return d;
}

// Config{}'s defaults in config_from_dict's shape (cells, h and obstacles left out): the
// test that they agree with the schema's defaults reads this.
nb::dict default_config() {
  const Config c;
  nb::dict d, physics, transfer, dc, time;
  d["particles_per_cell"] = c.particles_per_cell;
  d["seed"] = c.seed;
  nb::dict boundary;
  boundary["walls"] = c.no_slip_walls[0] ? "no_slip" : "free_slip";
  if (c.no_slip_walls[2] == c.no_slip_walls[0]) boundary["front_back"] = nb::none();
  else boundary["front_back"] = c.no_slip_walls[2] ? "no_slip" : "free_slip";
  d["boundary"] = boundary;
  physics["gravity"] = std::vector<double>(c.gravity.begin(), c.gravity.end());
  physics["density"] = c.density;
  physics["viscosity"] = c.viscosity;
  d["physics"] = physics;
  std::vector<std::string> effects;
  if (c.gravity_on) effects.push_back("gravity");
  if (c.pressure_on) effects.push_back("pressure");
  if (c.density_correction_on) effects.push_back("density_correction");
  if (c.viscosity_on) effects.push_back("viscosity");
  d["effects"] = effects;
  transfer["scheme"] = c.transfer == Transfer::pic ? "pic" : c.transfer == Transfer::flip ? "flip" : "apic";
  transfer["flip_ratio"] = c.flip_ratio;
  d["transfer"] = transfer;
  d["advection"] = c.advection == Advection::euler ? "euler" : "rk2";
  const DensityCorrectionSettings& s = c.density_correction;
  dc = solve_dict(s.solve);
  dc["mode"] = s.mode == DensityMode::off ? "off" : s.mode == DensityMode::always ? "always" : "adaptive";
  dc["alpha"] = s.alpha;
  dc["beta"] = s.beta;
  dc["scope"] = s.scope == DensityScope::global ? "global" : "local";
  dc["margin"] = s.margin;
  dc["max_error"] = s.max_error;
  dc["sides"] = s.sides == DensitySides::two_sided ? "two_sided" : "compress_only";
  dc["resample_above"] = s.resample ? nb::cast(s.resample_above) : nb::none();
  dc["passes"] = s.passes;
  d["density_correction"] = dc;
  nb::dict pressure = solve_dict(c.pressure);
  pressure["warm_start"] = c.pressure_warm_start;
  d["pressure"] = pressure;
  nb::dict visc = solve_dict(c.viscosity_solve);
  visc["method"] = c.viscosity_method == ViscosityMethod::implicit ? "implicit" : "explicit";
  d["viscosity_solver"] = visc;
  time["end"] = c.time_end;
  time["cfl"] = c.cfl;
  time["dt_max"] = c.dt_max;
  time["dt_min"] = c.dt_min;
  time["output_every"] = c.output_every;
  d["time"] = time;
  return d;
}

using AnyArray = nb::ndarray<nb::ro, nb::device::cpu>;

// (N, 3) float32 of any strides -> N rows of x, y, z.
std::vector<float> particle_rows(nb::handle object, const char* name) {
  AnyArray a;
  if (!nb::try_cast<AnyArray>(object, a)) value_error(std::string(name) + " must be a NumPy array");
  if (a.dtype() != nb::dtype<float>())
    value_error(std::string(name) + " must have dtype float32");
  if (a.ndim() != 2 || a.shape(1) != 3)
    value_error(std::string(name) + " must have shape (N, 3)");
  const std::size_t n = a.shape(0);
  const float* data = static_cast<const float*>(a.data());
  std::vector<float> rows(3 * n);
  for (std::size_t q = 0; q < n; ++q)
    for (int c = 0; c < 3; ++c) rows[3 * q + c] = data[q * a.stride(0) + c * a.stride(1)];
  return rows;
}

nb::dict stats_dict(const StepStats& s) {
  nb::dict d, stages;
  for (int n = 0; n < kStageCount; ++n)
    if (s.stage_ran[n]) stages[stage_name(static_cast<Stage>(n))] = s.stage_ns[n];
  d["stage_ns"] = stages;
  for_each_stat(s, [&](const char* name, auto value) { d[name] = value; });
  return d;
}

template <typename T>
using View = nb::ndarray<nb::numpy, const T>;

template <typename T>
View<T> view(const PySolver& self, const T* data, std::vector<std::size_t> shape, std::vector<std::int64_t> strides) {
  static const T empty{};
  return View<T>(data ? data : &empty, shape.size(), shape.data(), nb::find(&self), strides.data());
}

template <typename T>
View<T> grid_view(const PySolver& self, const Field<T>& f) {
  const Dims& d = f.dims;
  return view<T>(self, f.data.data(), {std::size_t(d.nx), std::size_t(d.ny), std::size_t(d.nz)},
                 {1, std::int64_t(d.nx), std::int64_t(d.nx) * d.ny});
}

Stage stage_or_error(const std::string& name) {
  const Stage stage = stage_from_name(name.c_str());
  if (stage == Stage::count) value_error("unknown stage '" + name + "'");
  return stage;
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "flipbench C++ reference solver (FLIP/PIC/APIC with implicit density projection)";
  m.def("version", &flipcore::version);
  m.def("default_config", &default_config, "The core's Config defaults, in the case schema's shape.");
  m.def("stage_names", [] { return std::vector<std::string>(std::begin(kStageNames), std::end(kStageNames)); },
        "The stages in the order a step runs them (stage_list.hpp).");
  m.def("build_info", [] {
    nb::dict d;
    d["compiler"] = std::string("g++ ") + __VERSION__;
    d["build_type"] = FLIPBENCH_BUILD_TYPE;
    d["flags"] = FLIPBENCH_CXX_FLAGS;
#ifdef _OPENMP
    d["openmp"] = _OPENMP;
#else
    d["openmp"] = nb::none();
#endif
    return d;
  });
  nb::exception<UnstableStep>(m, "UnstableStepError", PyExc_RuntimeError);

  nb::class_<PySolver>(m, "Solver")
      .def("__init__",
           [](PySolver* self, nb::dict config, nb::handle positions, nb::handle velocities, int threads) {
             const Config c = config_from_dict(config);
             const std::vector<float> x = particle_rows(positions, "positions");
             const std::vector<float> v = particle_rows(velocities, "velocities");
             if (x.size() != v.size()) value_error("positions and velocities must have the same number of rows");
             if (threads < 1) value_error("threads must be at least 1");
             nb::gil_scoped_release release;
             new (self) PySolver(c, x.data(), v.data(), x.size() / 3, threads);
           },
           nb::arg("config"), nb::arg("positions"), nb::arg("velocities"), nb::arg("threads") = 1)
      .def("step",
           [](PySolver& s) {
             StepStats stats;
             {
               Exclusive only(s);
               nb::gil_scoped_release release;
               stats = s.step();
             }
             return stats_dict(stats);
           })
      .def("advance_to",
           [](PySolver& s, double t) {
             std::vector<StepStats> taken;
             {
               Exclusive only(s);
               nb::gil_scoped_release release;
               taken = s.advance_to(t);
             }
             nb::list out;
             for (const StepStats& st : taken) out.append(stats_dict(st));
             return out;
           },
           nb::arg("t"))
      .def("run_stage",
           [](PySolver& s, const std::string& name) {
             const Stage stage = stage_or_error(name);
             Exclusive only(s);
             nb::gil_scoped_release release;
             return s.run_stage(stage);
           },
           nb::arg("name"), "Re-run one stage on the current state; returns its wall time in ns.")
      .def("stage_enabled", [](const PySolver& s, const std::string& name) { return s.stage_enabled(stage_or_error(name)); })
      .def_prop_rw("threads", [](const PySolver& s) { return s.threads(); },
                   [](PySolver& s, int t) {
                     if (t < 1) value_error("threads must be at least 1");
                     Exclusive only(s);
                     s.set_threads(t);
                   })
      .def_prop_ro("time", [](const PySolver& s) { return s.time(); })
      .def_prop_ro("steps", [](const PySolver& s) { return s.steps(); })
      .def_prop_ro("last_stats", [](const PySolver& s) { return stats_dict(s.last_stats()); })
      .def_prop_ro("memory_bytes",
                   [](const PySolver& s) {
                     const MemoryUse m = s.memory();
                     nb::dict d;
                     d["particles"] = m.particle_bytes;
                     d["grid"] = m.grid_bytes;
                     return d;
                   })
      .def_prop_ro("particle_count", [](const PySolver& s) { return s.state().particles.count; })
      .def_prop_ro("positions",
                   [](const PySolver& s) {
                     const Particles& p = s.state().particles;
                     return view<float>(s, p.position.data(), {p.count, 3}, {1, std::int64_t(p.count)});
                   })
      .def_prop_ro("velocities",
                   [](const PySolver& s) {
                     const Particles& p = s.state().particles;
                     return view<float>(s, p.velocity.data(), {p.count, 3}, {1, std::int64_t(p.count)});
                   })
      .def_prop_ro("particle_ids",
                   [](const PySolver& s) {
                     const Particles& p = s.state().particles;
                     return view<std::uint32_t>(s, p.id.data(), {p.count}, {1});
                   })
      .def_prop_ro("density", [](const PySolver& s) { return grid_view(s, s.state().density); })
      .def_prop_ro("cell_type", [](const PySolver& s) { return grid_view(s, s.state().projected_cell_type); })
      .def_prop_ro("pressure", [](const PySolver& s) { return grid_view(s, s.state().pressure); })
      .def_prop_ro("u", [](const PySolver& s) { return grid_view(s, s.state().velocity[0]); })
      .def_prop_ro("v", [](const PySolver& s) { return grid_view(s, s.state().velocity[1]); })
      .def_prop_ro("w", [](const PySolver& s) { return grid_view(s, s.state().velocity[2]); });
}
