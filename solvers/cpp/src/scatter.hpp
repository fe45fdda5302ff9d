#pragma once
// Lock-free parallel scatter: particles are sorted by cell (sort.cpp) into slabs
// four cells thick (state.cpp); all even slabs scatter in parallel, then all odd ones. Each
// slab is walked in sorted order by one thread, so every node receives its
// contributions in the same order whatever the thread count.
#include <algorithm>
#include <cstddef>

#include "flipcore/state.hpp"

namespace flipcore {

inline std::size_t key_plane(const State& s) {
  const CellSort& sort = s.sort;
  return std::size_t(s.cells.extent(sort.key_axes[0])) * std::size_t(s.cells.extent(sort.key_axes[1]));
}

template <typename Body>
void for_each_slab_colored(const State& s, Body body) {
  const CellSort& sort = s.sort;
  const std::size_t plane = key_plane(s);
  const int slab_extent = s.cells.extent(sort.slab_axis);
  for (int color = 0; color < 2; ++color) {
    const int slabs_of_color = (sort.slab_count - color + 1) / 2;
#pragma omp parallel for num_threads(s.threads) schedule(dynamic, 1) if (s.threads > 1 && slabs_of_color > 1)
    for (int n = 0; n < slabs_of_color; ++n) {
      const int slab = 2 * n + color;
      const int first = slab * sort.slab_thickness;
      const int last = std::min(slab_extent, first + sort.slab_thickness);
      const std::size_t begin = sort.bucket_start[std::size_t(first) * plane];
      const std::size_t end = sort.bucket_start[std::size_t(last) * plane];
      body(begin, end);
    }
  }
}

}  // namespace flipcore
