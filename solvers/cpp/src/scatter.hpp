#pragma once
// Lock-free parallel scatter: particles are sorted by cell (sort.cpp); the grid
// is cut into slabs four cells thick along the sort's slowest axis (state.cpp)
// and each slab into bands four cells wide along the middle axis. A tile is one
// slab x band; the tiles take four colours (slab parity, band parity), and two
// tiles of one colour are at least four cells apart on one axis, so all tiles
// of a colour scatter in parallel. A 25^3 grid has 49 tiles, about 12 per
// colour: enough for two threads to share even a blob in one corner, which
// whole slabs (two per colour there) do not. Each tile is walked in sorted
// order by one thread and the colours in order, so every node receives its
// contributions in the same order whatever the thread count.
#include <algorithm>
#include <cstddef>

#include "flipcore/state.hpp"
#include "parallel.hpp"

namespace flipcore {

// Bands are as thick as slabs; an axis shorter than two bands is one band.
inline int band_count(const State& s) {
  const int extent = s.cells.extent(s.sort.key_axes[1]), t = s.sort.slab_thickness;
  return extent >= 2 * t ? (extent + t - 1) / t : 1;
}

inline std::size_t key_plane(const State& s) {
  const CellSort& sort = s.sort;
  return std::size_t(s.cells.extent(sort.key_axes[0])) * std::size_t(s.cells.extent(sort.key_axes[1]));
}

// Calls body(begin, end) for each sorted particle range of tile (slab, band):
// one range per cell plane of the slab, in sorted order.
template <typename Body>
void for_each_tile_range(const State& s, int slab, int band, int bands, Body&& body) {
  const CellSort& sort = s.sort;
  const std::size_t row = std::size_t(s.cells.extent(sort.key_axes[0])), plane = key_plane(s);
  const int rows = s.cells.extent(sort.key_axes[1]);
  const int first_row = bands > 1 ? band * sort.slab_thickness : 0;
  const int last_row = bands > 1 ? std::min(rows, first_row + sort.slab_thickness) : rows;
  const int first = slab * sort.slab_thickness;
  const int last = std::min(s.cells.extent(sort.slab_axis), first + sort.slab_thickness);
  for (int p = first; p < last; ++p) {
    const std::size_t at = std::size_t(p) * plane;
    body(sort.bucket_start[at + row * std::size_t(first_row)], sort.bucket_start[at + row * std::size_t(last_row)]);
  }
}

// Inside a parallel region (or serially outside one): the team shares the
// tiles of each colour, the colours in turn, with `team`'s barrier after each.
template <typename Body>
void scatter_tiles(const State& s, StageTeam& team, Body body) {
  const CellSort& sort = s.sort;
  const int bands = band_count(s);
  for (int color = 0; color < 4; ++color) {
    const int slab_parity = color & 1, band_parity = color >> 1;
    const int slabs_of_color = (sort.slab_count - slab_parity + 1) / 2;
    const int bands_of_color = (bands - band_parity + 1) / 2;
    const int tiles = slabs_of_color * bands_of_color;
#pragma omp for schedule(dynamic, 1) nowait
    for (int n = 0; n < tiles; ++n) {
      const int slab = 2 * (n / bands_of_color) + slab_parity, band = 2 * (n % bands_of_color) + band_parity;
      for_each_tile_range(s, slab, band, bands, body);
    }
    team.wait();
  }
}

// Scatter stages open one parallel region on two threads or more, whatever the
// particle count (so that small scenes test the colouring too).
inline bool scatter_in_parallel(const State& s) { return s.threads > 1; }

template <typename Body>
void for_each_slab_colored(const State& s, Body body) {
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (scatter_in_parallel(s))
  scatter_tiles(s, team, body);
}

}  // namespace flipcore
