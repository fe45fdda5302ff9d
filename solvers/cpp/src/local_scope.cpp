// Stage 2's local scope (docs/method.md stage 2): the correction solves only on
// a window around the triggered cells, and moves only the particles near it.
// The window is the triggered cells grown by `margin` cells along every axis
// (a box of 2 margin + 1 cells around each), restricted to the global solve's
// cells. Outside it q = 0, as in air, so the excess leaves through the window's
// edge into the fluid around it (a closed edge was measured further from the
// global field; docs/method.md). The work per step scales with the window's
// bounding box, except for a few byte-wide passes over the grid; every buffer
// lives in DensityCorrectionBuffers, sized once.
#include <algorithm>
#include <array>

#include "flipcore/stages.hpp"
#include "internal.hpp"

namespace flipcore {
namespace {

struct Box {
  int lo[3], hi[3];  // cells lo..hi-1 per axis; empty when hi <= lo on some axis
  bool empty() const { return hi[0] <= lo[0] || hi[1] <= lo[1] || hi[2] <= lo[2]; }
};

// out = in grown by `reach` cells along `axis` (clipped at the domain) on the
// lines of `box`, whose extent along `axis` must already hold the result: a
// cell is set when a set cell lies within `reach` of it on its line. Two
// sweeps per line: the distance to the last set cell behind, to the next ahead.
void dilate_along(const Dims& d, const Box& box, int axis, int reach, const std::vector<std::uint8_t>& in,
                  std::vector<std::uint8_t>& out) {
  const int b_axis = axis == 0 ? 1 : 0, c_axis = axis == 2 ? 1 : 2;
  const std::ptrdiff_t stride = d.stride(axis);
  const int first = box.lo[axis], end = box.hi[axis];
  for (int c = box.lo[c_axis]; c < box.hi[c_axis]; ++c)
    for (int b = box.lo[b_axis]; b < box.hi[b_axis]; ++b) {
      int at[3];
      at[axis] = 0, at[b_axis] = b, at[c_axis] = c;
      const std::size_t start = d.index(at[0], at[1], at[2]);
      int last = first - reach - 1;
      for (int i = first; i < end; ++i) {
        const std::size_t cell = start + std::size_t(i) * stride;
        if (in[cell]) last = i;
        out[cell] = i - last <= reach;
      }
      int next = end + reach;
      for (int i = end - 1; i >= first; --i) {
        const std::size_t cell = start + std::size_t(i) * stride;
        if (in[cell]) next = i;
        out[cell] = out[cell] || next - i <= reach;
      }
    }
}

// The box around the set cells of `cells`, grown by `reach` and clipped.
Box grown_bounds(const Dims& d, const std::vector<std::uint8_t>& cells, int reach) {
  Box box{{d.nx, d.ny, d.nz}, {0, 0, 0}};
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j) {
      const std::uint8_t* row = cells.data() + d.index(0, j, k);
      const int at[2] = {j, k};
      for (int i = 0; i < d.nx; ++i) {
        if (!row[i]) continue;
        box.lo[0] = std::min(box.lo[0], i), box.hi[0] = std::max(box.hi[0], i + 1);
        for (int a = 1; a < 3; ++a)
          box.lo[a] = std::min(box.lo[a], at[a - 1]), box.hi[a] = std::max(box.hi[a], at[a - 1] + 1);
      }
    }
  if (box.empty()) return box;
  for (int a = 0; a < 3; ++a) {
    box.lo[a] = std::max(box.lo[a] - reach, 0);
    box.hi[a] = std::min(box.hi[a] + reach, d.extent(a));
  }
  return box;
}

}  // namespace

void restrict_to_local_window(State& s) {
  DensityCorrectionBuffers& dc = *s.dc;
  const Dims& d = s.cells;
  const int margin = s.config.density_correction.margin;
  std::vector<std::uint8_t>& solve = dc.solve_cell.data;
  std::vector<std::uint8_t>& seed = dc.window_scratch[0].data;
  std::vector<std::uint8_t>& swept = dc.window_scratch[1].data;
  std::vector<std::uint8_t>& window = dc.window_scratch[2].data;
  for (std::size_t c = 0; c < solve.size(); ++c) seed[c] = solve[c] & dc.triggered[c];
  const Box box = grown_bounds(d, seed, margin);
  std::fill(window.begin(), window.end(), std::uint8_t{0});
  if (!box.empty()) {
    dilate_along(d, box, 0, margin, seed, swept);
    dilate_along(d, box, 1, margin, swept, seed);
    dilate_along(d, box, 2, margin, seed, window);
  }
  for (std::size_t c = 0; c < solve.size(); ++c) solve[c] &= window[c];
}

const std::vector<std::uint32_t>& list_window_particles(State& s) {
  DensityCorrectionBuffers& dc = *s.dc;
  // A particle's face stencils reach the faces of the 3x3x3 cells around its
  // own, and grad q is 0 on every face without a solve cell beside it: only
  // particles in the solve cells' bounding box grown by one cell can move.
  // Stage 1 sorted the particles by cell and nothing has left its cell since
  // (resampling re-places particles inside theirs), so the box's particles are
  // its cells' rows of the sort.
  const Box box = grown_bounds(s.cells, dc.solve_cell.data, 1);
  std::vector<std::uint32_t>& list = dc.window_particles;
  list.clear();
  list.reserve(s.particles.count);  // once: the particle count does not change
  if (box.empty()) return list;
  const std::array<int, 3>& ax = s.sort.key_axes;
  const std::size_t run = std::size_t(box.hi[ax[0]] - box.lo[ax[0]]);
  int c[3];
  c[ax[0]] = box.lo[ax[0]];
  for (c[ax[2]] = box.lo[ax[2]]; c[ax[2]] < box.hi[ax[2]]; ++c[ax[2]])
    for (c[ax[1]] = box.lo[ax[1]]; c[ax[1]] < box.hi[ax[1]]; ++c[ax[1]]) {
      // One run of keys along the fastest sort axis: contiguous rows.
      const std::size_t key = sort_key(s, c);
      const std::uint32_t first = s.sort.bucket_start[key];
      const std::uint32_t end = s.sort.bucket_start[key + run];
      for (std::uint32_t q = first; q < end; ++q) list.push_back(q);
    }
  return list;
}

bool window_particles_stay_near_their_cells(const State& s) {
  // Stage 1 sorted every particle into its cell this step; only the window's
  // particles have moved since. If each of them is still within one cell of
  // its sorted cell along the two tiled axes, every particle lies within the
  // sort's slack of its tile (particles_stay_in_sorted_slabs, one cell), and
  // P2G can scatter without a re-sort. Sufficient, not necessary: false asks
  // the full check.
  if (!s.sort.valid) return false;
  const Box box = grown_bounds(s.cells, s.dc->solve_cell.data, 1);
  if (box.empty()) return true;
  const std::array<int, 3>& ax = s.sort.key_axes;
  const int tiled[2] = {ax[1], ax[2]};
  int c[3];
  for (c[ax[2]] = box.lo[ax[2]]; c[ax[2]] < box.hi[ax[2]]; ++c[ax[2]])
    for (c[ax[1]] = box.lo[ax[1]]; c[ax[1]] < box.hi[ax[1]]; ++c[ax[1]])
      for (c[ax[0]] = box.lo[ax[0]]; c[ax[0]] < box.hi[ax[0]]; ++c[ax[0]]) {
        const std::size_t key = sort_key(s, c);
        for (std::uint32_t q = s.sort.bucket_start[key]; q < s.sort.bucket_start[key + 1]; ++q)
          for (int a : tiled) {
            const int now = sort_cell_coordinate(s.particles.pos(a)[q], s.inv_h, s.cells.extent(a));
            if (now < c[a] - 1 || now > c[a] + 1) return false;
          }
      }
  return true;
}

}  // namespace flipcore
