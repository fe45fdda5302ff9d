#pragma once
// Helpers shared by several stage files; not part of the library interface.
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "flipcore/state.hpp"
#include "poisson.hpp"

namespace flipcore {

PoissonWorkspace& poisson_workspace(State& s);

class StageTeam;  // parallel.hpp

// The counting sort's (sort.cpp) values shared by its team: the key blocks'
// totals and each chunk's largest squared speed.
struct SortPass {
  // The histogram's fixed chunk count (not one per thread): the stable order
  // then never depends on the thread count.
  static constexpr int kChunks = 4;
  // Key blocks of the parallel prefix sum over the histogram.
  static constexpr std::size_t kPrefixBlocks = 64;
  int chunks = 1;
  std::array<std::uint32_t, kPrefixBlocks> block_total{};
  std::array<double, kChunks> chunk_speed2{};
};
// sort_particles_by_cell (stages.hpp) in three parts, so that a stage can run
// the sort inside its own parallel region: begin_sort before the region,
// sort_in_team by the whole team (or one thread outside a region), then,
// once the region has ended, end_sort.
void begin_sort(State& s, SortPass& pass);
void sort_in_team(State& s, SortPass& pass, StageTeam& team);
void end_sort(State& s, const SortPass& pass);
// particles_stay_in_sorted_slabs as a team's work inside a parallel region:
// sets `left` if a particle left its tile's slack; no barrier at the end.
void check_sorted_slabs_in_team(const State& s, std::atomic<bool>& left);
// Reserves the resampling buffers for the densest cell possible (resample.cpp).
void reserve_resample_buffers(State& s);

// The cell coordinate the sort (sort.cpp) gives position x on an axis of n cells:
// positions are finite and >= 0 (kept inside), so truncation is floor.
inline int sort_cell_coordinate(float x, float inv_h, int n) {
  const float g = x * inv_h;
  const int c = g > 0.0f ? static_cast<int>(g) : 0;
  return c >= n ? n - 1 : c;
}

// visit(face, lower): every face (i, j, k) of component a with a cell on both
// sides (not on the domain boundary); the cell above is the face's (i, j, k),
// the one below `lower` (one less along a).
template <typename Visit>
void for_each_interior_face(const Dims& cells, int a, Visit&& visit) {
  const Dims d = face_dims(cells, a);
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const int face[3] = {i, j, k};
        if (face[a] == 0 || face[a] == cells.extent(a)) continue;
        int lower[3] = {i, j, k};
        lower[a] -= 1;
        visit(face, lower);
      }
}

// The sort's key of cell c (its bucket in s.sort.bucket_start): the coordinates
// along s.sort.key_axes, fastest first. A local SortKey keeps the extents in
// registers in the sort's per-particle loop (sort.cpp).
// Keys are 32-bit, as the sort stores them (CellSort::key).
struct SortKey {
  std::array<int, 3> axes;
  std::uint32_t n0, n1;
  explicit SortKey(const State& s)
      : axes(s.sort.key_axes),
        n0(std::uint32_t(s.cells.extent(axes[0]))),
        n1(std::uint32_t(s.cells.extent(axes[1]))) {}
  // From the coordinates along axes[0], axes[1], axes[2].
  std::uint32_t of_key_coordinates(int c0, int c1, int c2) const {
    return std::uint32_t(c0) + n0 * (std::uint32_t(c1) + n1 * std::uint32_t(c2));
  }
  std::size_t operator()(const int c[3]) const { return of_key_coordinates(c[axes[0]], c[axes[1]], c[axes[2]]); }
};
inline std::size_t sort_key(const State& s, const int c[3]) { return SortKey(s)(c); }
// Neighbour bits of the cell's non-solid faces.
std::uint8_t open_neighbours(const State& s, int i, int j, int k);
// target -= factor * (q_upper - q_lower) / h on every non-solid face. With
// `solved` (the workspace whose solution q is: 0 off its unknowns), face rows
// between two cell rows without an unknown are skipped where that is exact.
void subtract_cell_gradient(State& s, const std::vector<double>& q, double factor, FaceFields& target,
                            const PoissonWorkspace* solved = nullptr);

}  // namespace flipcore
