// Native benchmark: builds one of the case library's scenes in code (mirroring
// cases/dense_blob and cases/dam_break_3d), warms up, times N steps and prints
// the median step and per-stage medians. `flipbench bench` is the harness-side
// equivalent that runs the real YAML case through the nanobind module.
//
//   flipcore_bench [dense_blob|dam_break_3d] [--steps N] [--warmup W] [--threads T] [--refine R]
//                  [--json FILE] [--cold-pressure] [--multigrid] [--preconditioner P]
//   flipcore_bench triad [--threads T]
//
// --json FILE writes the result in the shape of `flipbench bench --json`
// (median_ms, iqr_ms, std_ms, stages, stage_stats, ...), so that
// `flipbench bench --compare BASE.json NEW.json` compares two native builds.
// It also prints the mean pressure CG iterations and a checksum of the final
// particles (equal checksums: bit-identical steps). Each pressure solve starts
// from the previous step's pressure (Config::pressure_warm_start, on as in the
// cases); --cold-pressure starts it from zero (--warm-pressure, the default, is
// still accepted). --preconditioner P (mic0, mic0_blocks, ic0, none) sets the
// pressure and density-correction solves' preconditioner (default mic0).
//
// `triad` measures the machine's memory bandwidth as STREAM does (a = b + s c
// on three float64 arrays, 24 bytes per element, best of 10 passes; 256 MiB
// and 8 MiB arrays), the bound of the roofline note in solvers/cpp/README.md.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "flipcore/solver.hpp"
#include "lattice_counts.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

// Under `valgrind --tool=callgrind` the counters are zeroed after the warm-up,
// so the profile holds the timed steps only (a no-op outside valgrind).
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define FLIPBENCH_ZERO_PROFILE() CALLGRIND_ZERO_STATS
#else
#define FLIPBENCH_ZERO_PROFILE() ((void)0)
#endif

// The commit the benchmark was configured from (bench/CMakeLists.txt), so that
// a --json result says which build it timed.
#ifndef FLIPBENCH_COMMIT
#define FLIPBENCH_COMMIT "unknown"
#endif

using namespace flipcore;

namespace {

struct Scene {
  Config config;
  std::vector<float> positions, velocities;
};

void fill_box(Scene& s, const Vec3d& lo, const Vec3d& hi, double density_ratio) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> jitter(-0.25, 0.25);
  // The harness's rows per axis (lattice_counts.hpp), so both benches time the same particle count.
  const double per_cell = s.config.particles_per_cell * density_ratio;
  const double h = s.config.h;
  const lattice::Counts n =
      lattice::counts({(hi[0] - lo[0]) / h, (hi[1] - lo[1]) / h, (hi[2] - lo[2]) / h}, per_cell,
                      std::max(1.0, 1.0 / std::cbrt(per_cell)));
  for (int k = 0; k < n[2]; ++k)
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i) {
        const int at[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          const double step = (hi[a] - lo[a]) / n[a];
          s.positions.push_back(float(lo[a] + (at[a] + 0.5 + jitter(rng)) * step));
          s.velocities.push_back(0.0f);
        }
      }
}

Scene dense_blob() {
  Scene s;
  Config& c = s.config;
  c.cells = {25, 25, 25};
  c.h = 0.01;
  c.particles_per_cell = 14;
  c.density_correction_on = true;
  c.density_correction.mode = DensityMode::adaptive;
  c.density_correction.alpha = 1.2;
  c.density_correction.solve = {1e-4, 200, Preconditioner::mic0};
  c.pressure = {1e-5, 500, Preconditioner::mic0};
  c.dt_max = 0.005;
  c.output_every = 0.05;
  c.time_end = 2.0;
  fill_box(s, {0, 0, 0}, {0.125, 0.125, 0.125}, 4.39);
  return s;
}

Scene dam_break_3d(double refine) {
  Scene s;
  Config& c = s.config;
  c.cells = {int(std::lround(40 * refine)), int(std::lround(20 * refine)), int(std::lround(20 * refine))};
  c.h = 1.0 / c.cells[0];
  c.particles_per_cell = 8;
  c.pressure = {1e-5, 500, Preconditioner::mic0};
  c.dt_max = 0.005;
  c.output_every = 0.02;
  fill_box(s, {0, 0, 0}, {0.4, 0.3, 0.5}, 1.0);
  return s;
}

// Quantile p of v by linear interpolation between order statistics (Python's
// statistics.quantiles(method="inclusive"), so both benches agree).
double quantile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double at = p * double(v.size() - 1);
  const std::size_t lo = std::size_t(at);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (at - double(lo)) * (v[hi] - v[lo]);
}

double median(const std::vector<double>& v) { return quantile(v, 0.5); }

// FNV-1a over the bytes of the particle positions and velocities (in input-id
// order, so the sort's row order does not enter): equal for two builds whose
// steps gave bit-identical particles.
std::uint64_t particle_checksum(const State& state) {
  const Particles& p = state.particles;
  std::vector<float> rows(6 * p.count);
  for (std::size_t q = 0; q < p.count; ++q)
    for (int a = 0; a < 3; ++a) {
      rows[6 * p.id[q] + a] = p.pos(a)[q];
      rows[6 * p.id[q] + 3 + a] = p.vel(a)[q];
    }
  std::uint64_t hash = 1469598103934665603ull;
  const unsigned char* byte = reinterpret_cast<const unsigned char*>(rows.data());
  for (std::size_t i = 0; i < rows.size() * sizeof(float); ++i) hash = (hash ^ byte[i]) * 1099511628211ull;
  return hash;
}

struct Spread {
  double median, iqr, std, min, max;
};

Spread spread(const std::vector<double>& v) {
  double mean = 0.0, square = 0.0;
  for (double x : v) mean += x / double(v.size());
  for (double x : v) square += (x - mean) * (x - mean);
  const double std = v.size() > 1 ? std::sqrt(square / double(v.size() - 1)) : 0.0;
  return {median(v), quantile(v, 0.75) - quantile(v, 0.25), std, *std::min_element(v.begin(), v.end()),
          *std::max_element(v.begin(), v.end())};
}

void print_spread(std::FILE* out, const Spread& s) {
  std::fprintf(out, "\"median_ms\": %.3f, \"iqr_ms\": %.3f, \"std_ms\": %.3f, \"min_ms\": %.3f, \"max_ms\": %.3f",
               s.median, s.iqr, s.std, s.min, s.max);
}

bool write_json(const std::string& path, const std::string& scene, std::size_t particles, int threads,
                const std::vector<double>& total, const std::vector<std::vector<double>>& stage, int dc_runs) {
  const std::string temporary = path + ".tmp";
  std::FILE* out = std::fopen(temporary.c_str(), "w");
  if (!out) return false;
  std::fprintf(out, "{\"case\": \"%s\", \"solver\": \"cpp-native\", \"threads\": %d, \"steps\": %zu, "
               "\"particles\": %zu, \"dc_steps\": %d, \"commit\": \"%s\", ", scene.c_str(), threads, total.size(),
               particles, dc_runs, FLIPBENCH_COMMIT);
  print_spread(out, spread(total));
  const char* separator = "";
  std::fprintf(out, ", \"stages\": {");
  for (int k = 0; k < kStageCount; ++k)
    if (!stage[k].empty()) {
      std::fprintf(out, "%s\"%s\": %.3f", separator, stage_name(static_cast<Stage>(k)), median(stage[k]));
      separator = ", ";
    }
  separator = "";
  std::fprintf(out, "}, \"stage_stats\": {");
  for (int k = 0; k < kStageCount; ++k)
    if (!stage[k].empty()) {
      std::fprintf(out, "%s\"%s\": {", separator, stage_name(static_cast<Stage>(k)));
      print_spread(out, spread(stage[k]));
      std::fprintf(out, "}");
      separator = ", ";
    }
  std::fprintf(out, "}}\n");
  const bool written = std::fclose(out) == 0;
  return written && std::rename(temporary.c_str(), path.c_str()) == 0;
}

// Best triad bandwidth [GB/s] on `threads` threads over `n` elements.
double triad_bandwidth(std::size_t n, int threads) {
  std::vector<double> a(n), b(n), c(n);
  const long count = long(n);
  // First touch by the threads that stream the arrays (their memory nodes).
#pragma omp parallel for num_threads(threads) schedule(static)
  for (long i = 0; i < count; ++i) {
    a[std::size_t(i)] = 0.0;
    b[std::size_t(i)] = 1.0;
    c[std::size_t(i)] = 2.0;
  }
  double best = 0.0;
  const double scalar = 3.0;
  for (int pass = 0; pass < 10; ++pass) {
    const auto start = std::chrono::steady_clock::now();
#pragma omp parallel for num_threads(threads) schedule(static)
    for (long i = 0; i < count; ++i) a[std::size_t(i)] = b[std::size_t(i)] + scalar * c[std::size_t(i)];
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    best = std::max(best, 24.0 * double(n) / seconds * 1e-9);
  }
  if (a[n / 2] != 7.0) std::fprintf(stderr, "triad: wrong result %g\n", a[n / 2]);
  return best;
}

int run_triad(int threads) {
  // 3 x 256 MiB: beyond the caches (this Xeon reports 480 MiB of L3); 3 x 8 MiB:
  // beyond L2 but about dense_blob's working set, served from L3.
  for (const std::size_t n : {std::size_t(1) << 25, std::size_t(1) << 20}) {
    std::printf("triad a = b + s*c, %zu float64 elements per array (%.0f MiB in all), best of 10 passes\n", n,
                3.0 * 8.0 * double(n) / (1 << 20));
    for (int t = 1; t <= threads; ++t)
      std::printf("  %d thread%s  %6.2f GB/s\n", t, t > 1 ? "s" : " ", triad_bandwidth(n, t));
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scene = "dense_blob";
  int steps = 50, warmup = 10, threads = 2;
  double refine = 1.0;
  std::string json;
  bool warm_pressure = Config{}.pressure_warm_start;  // on, as the case key's default
  bool multigrid = false;      // SolveSettings::multigrid of the pressure
  std::string preconditioner = "mic0";  // of the pressure and density-correction solves
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--steps" && has_value) steps = std::atoi(argv[++i]);
    else if (arg == "--warmup" && has_value) warmup = std::atoi(argv[++i]);
    else if (arg == "--threads" && has_value) threads = std::atoi(argv[++i]);
    else if (arg == "--refine" && has_value) refine = std::atof(argv[++i]);
    else if (arg == "--json" && has_value) json = argv[++i];
    else if (arg == "--warm-pressure") warm_pressure = true;
    else if (arg == "--cold-pressure") warm_pressure = false;
    else if (arg == "--multigrid") multigrid = true;
    else if (arg == "--preconditioner" && has_value) preconditioner = argv[++i];
    else if (arg == "dense_blob" || arg == "dam_break_3d" || arg == "triad") scene = arg;
    else {
      std::fprintf(stderr, "usage: flipcore_bench [dense_blob|dam_break_3d|triad] [--steps N] [--warmup W] "
                           "[--threads T] [--refine R] [--json FILE] [--cold-pressure] [--multigrid] "
                           "[--preconditioner mic0|mic0_blocks|ic0|none]\n");
      return 2;
    }
  }
  if (steps < 1 || warmup < 0 || threads < 1 || !(refine > 0)) {
    std::fprintf(stderr, "flipcore_bench: steps and threads must be >= 1, warmup >= 0, refine > 0\n");
    return 2;
  }
  if (scene == "triad") return run_triad(threads);
  Scene s = scene == "dense_blob" ? dense_blob() : dam_break_3d(refine);
  s.config.pressure_warm_start = warm_pressure;
  s.config.pressure.multigrid = multigrid;
  try {
    s.config.pressure.preconditioner = s.config.density_correction.solve.preconditioner =
        parse_preconditioner(preconditioner);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "flipcore_bench: --preconditioner: %s\n", e.what());
    return 2;
  }
  Solver solver(s.config, s.positions.data(), s.velocities.data(), s.positions.size() / 3, threads);
  for (int n = 0; n < warmup; ++n) solver.step();
  FLIPBENCH_ZERO_PROFILE();
  std::vector<double> total;
  std::vector<std::vector<double>> stage(kStageCount);
  int dc_runs = 0;
  long pressure_iterations = 0, dc_iterations = 0;
  double worst_residual = 0.0;
  for (int n = 0; n < steps; ++n) {
    const StepStats& st = solver.step();
    total.push_back(st.total_ns * 1e-6);
    dc_runs += st.dc_triggered;
    pressure_iterations += st.pressure_iterations;
    dc_iterations += st.dc_iterations;
    worst_residual = std::max(worst_residual, st.pressure_residual);
    for (int k = 0; k < kStageCount; ++k)
      if (st.stage_ran[k]) stage[k].push_back(st.stage_ns[k] * 1e-6);
  }
  std::printf("scene %s  particles %zu  cells %dx%dx%d  threads %d  steps %d (after %d warm-up)\n",
              scene.c_str(), s.positions.size() / 3, s.config.cells[0], s.config.cells[1], s.config.cells[2],
              threads, steps, warmup);
  std::printf("step median %.3f ms  min %.3f  max %.3f  density correction ran in %d steps\n", median(total),
              *std::min_element(total.begin(), total.end()), *std::max_element(total.begin(), total.end()),
              dc_runs);
  for (int k = 0; k < kStageCount; ++k)
    if (!stage[k].empty()) std::printf("  %-20s %8.3f ms\n", stage_name(static_cast<Stage>(k)), median(stage[k]));
  std::printf("pressure CG (%s): %.2f iterations per step (mean), worst relative residual %.3g\n",
              preconditioner.c_str(), double(pressure_iterations) / steps, worst_residual);
  std::printf("density-correction CG: %.2f iterations per run (mean)\n",
              dc_runs > 0 ? double(dc_iterations) / dc_runs : 0.0);
  std::printf("particle checksum %016llx\n", static_cast<unsigned long long>(particle_checksum(solver.state())));
  if (!json.empty() && !write_json(json, scene, s.positions.size() / 3, threads, total, stage, dc_runs)) {
    std::fprintf(stderr, "flipcore_bench: cannot write %s\n", json.c_str());
    return 2;
  }
  return 0;
}
