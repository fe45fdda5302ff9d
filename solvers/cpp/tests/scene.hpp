#pragma once
// Small scenes for the tests: a config plus jittered-lattice particles.
#include <cmath>
#include <random>
#include <vector>

#include "flipcore/config.hpp"
#include "flipcore/solver.hpp"

namespace flipcore::testing {

struct Scene {
  Config config;
  std::vector<float> positions, velocities;  // rows of x, y, z
  std::size_t count() const { return positions.size() / 3; }
  Solver solver(int threads = 1) const {
    return Solver(config, positions.data(), velocities.data(), count(), threads);
  }
};

inline Scene make_scene(int nx, int ny, int nz, double h) {
  Scene s;
  s.config.cells = {nx, ny, nz};
  s.config.h = h;
  s.config.time_end = 100.0;
  s.config.output_every = 1.0;
  return s;
}

// Fills [lo, hi) with particles_per_cell * density_ratio jittered particles per cell.
inline void add_box(Scene& s, Vec3d lo, Vec3d hi, double density_ratio = 1.0, Vec3d velocity = {0, 0, 0},
                    unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.25, 0.25);
  const double spacing = s.config.h / std::cbrt(s.config.particles_per_cell * density_ratio);
  int n[3];
  double step[3];
  for (int a = 0; a < 3; ++a) {
    n[a] = std::max(1, int(std::lround((hi[a] - lo[a]) / spacing)));
    step[a] = (hi[a] - lo[a]) / n[a];
  }
  for (int k = 0; k < n[2]; ++k)
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i) {
        const int at[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          s.positions.push_back(float(lo[a] + (at[a] + 0.5 + jitter(rng)) * step[a]));
          s.velocities.push_back(float(velocity[a]));
        }
      }
}

}  // namespace flipcore::testing
