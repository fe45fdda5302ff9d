// Counting sort of the particles by cell (stable, so the order does not depend
// on the thread count); it also yields N_i for the cell classification.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>

#include "dispatch.hpp"
#include "flipcore/stages.hpp"
#include "internal.hpp"
#include "parallel.hpp"
#include "scatter.hpp"

namespace flipcore {
namespace {

// How many cells a particle may leave its sorted slab by and still scatter
// without a race (state.cpp sizes the slabs for it).
constexpr int kSlabSlack = 1;

constexpr int kChunks = SortPass::kChunks;
constexpr std::size_t kPrefixBlocks = SortPass::kPrefixBlocks;

// The particles of histogram chunk c: [n c / chunks, n (c + 1) / chunks).
std::size_t chunk_begin(std::size_t n, int c, int chunks) { return n * std::size_t(c) / std::size_t(chunks); }

// The sort keys of particles [begin, end), in a loop of its own, which GCC
// vectorises (float to int conversions and clamps, lane by lane).
FLIPBENCH_KERNEL void chunk_keys(const float* x0, const float* x1, const float* x2, float inv_h, const SortKey key_of,
                                 int n0, int n1, int n2, std::size_t begin, std::size_t end, std::uint32_t* key) {
  for (std::size_t q = begin; q < end; ++q)
    key[q] = key_of.of_key_coordinates(sort_cell_coordinate(x0[q], inv_h, n0), sort_cell_coordinate(x1[q], inv_h, n1),
                                       sort_cell_coordinate(x2[q], inv_h, n2));
}

// Keys of chunk c's particles and their counts per key (the chunk's histogram row).
void count_chunk(State& s, int c, int chunks) {
  const Particles& p = s.particles;
  const std::array<int, 3>& ax = s.sort.key_axes;
  const std::size_t keys = s.cells.size();
  std::uint32_t* key = s.sort.key.data();
  std::uint32_t* hist = s.sort.histogram.data() + std::size_t(c) * keys;
  std::fill(hist, hist + keys, 0u);
  const std::size_t begin = chunk_begin(p.count, c, chunks), end = chunk_begin(p.count, c + 1, chunks);
  chunk_keys(p.pos(ax[0]), p.pos(ax[1]), p.pos(ax[2]), s.inv_h, SortKey(s), s.cells.extent(ax[0]),
             s.cells.extent(ax[1]), s.cells.extent(ax[2]), begin, end, key);
  for (std::size_t q = begin; q < end; ++q) ++hist[key[q]];
}

// Four float64 lanes (GCC/Clang vector extensions, as transfer.cpp's pairs):
// the loop below keeps its maxima in registers, where a lane array on the
// stack was loaded and stored back for every group of particles.
using Float4 = float __attribute__((vector_size(16)));
using Double4 = double __attribute__((vector_size(32)));
using Mask4 = long long __attribute__((vector_size(32)));

// The largest squared speed of chunk c's particles (NaN if any is), in a
// vectorised loop of its own after the chunk's keys (the velocities are then in
// L2). The time step needs max |v| each step; measured here, inside the sort's
// region, it costs no parallel region of its own. A maximum is the same in any
// order, so four lanes give the serial loop's value.
FLIPBENCH_KERNEL double chunk_max_speed2(const Particles& p, int c, int chunks) {
  const float *vx = p.vel(0), *vy = p.vel(1), *vz = p.vel(2);
  const std::size_t begin = chunk_begin(p.count, c, chunks), end = chunk_begin(p.count, c + 1, chunks);
  Double4 lane = {0.0, 0.0, 0.0, 0.0};
  Mask4 not_a_number = {0, 0, 0, 0};
  std::size_t q = begin;
  for (; q + 4 <= end; q += 4) {
    Float4 fx, fy, fz;
    std::memcpy(&fx, vx + q, sizeof fx);
    std::memcpy(&fy, vy + q, sizeof fy);
    std::memcpy(&fz, vz + q, sizeof fz);
    const Double4 x = __builtin_convertvector(fx, Double4), y = __builtin_convertvector(fy, Double4),
                  z = __builtin_convertvector(fz, Double4), s2 = x * x + y * y + z * z;
    lane = s2 > lane ? s2 : lane;
    not_a_number |= s2 != s2;
  }
  double m = 0.0;
  bool nan = false;
  for (int l = 0; l < 4; ++l) {
    m = lane[l] > m ? lane[l] : m;
    nan = nan || not_a_number[l] != 0;
  }
  for (; q < end; ++q) {
    const double x = vx[q], y = vy[q], z = vz[q], s2 = x * x + y * y + z * z;
    m = s2 > m ? s2 : m;
    nan = nan || s2 != s2;
  }
  return nan ? std::numeric_limits<double>::quiet_NaN() : m;
}

// Keys [b K / blocks, (b + 1) K / blocks) of the prefix sum's block b.
std::size_t key_block_begin(std::size_t keys, std::size_t b) { return keys * b / kPrefixBlocks; }

// Total count of the keys of block b over all chunks.
std::uint32_t key_block_total(const CellSort& sort, std::size_t keys, std::size_t b, int chunks) {
  std::uint32_t total = 0;
  for (int c = 0; c < chunks; ++c) {
    const std::uint32_t* hist = sort.histogram.data() + std::size_t(c) * keys;
    for (std::size_t k = key_block_begin(keys, b); k < key_block_begin(keys, b + 1); ++k) total += hist[k];
  }
  return total;
}

// Turns block b's histogram entries in place into write offsets (key-major,
// chunks in order within a key: the sort is stable) and fills bucket_start.
void key_block_offsets(CellSort& sort, std::size_t keys, std::size_t b, int chunks, std::uint32_t running) {
  for (std::size_t k = key_block_begin(keys, b); k < key_block_begin(keys, b + 1); ++k) {
    sort.bucket_start[k] = running;
    for (int c = 0; c < chunks; ++c) {
      std::uint32_t& slot = sort.histogram[std::size_t(c) * keys + k];
      const std::uint32_t size = slot;
      slot = running;
      running += size;
    }
  }
}

// The sorted row of each of chunk c's particles: source[row] = its old row.
void place_chunk(CellSort& sort, std::size_t n, std::size_t keys, int c, int chunks) {
  std::uint32_t* offset = sort.histogram.data() + std::size_t(c) * keys;
  for (std::size_t q = chunk_begin(n, c, chunks); q < chunk_begin(n, c + 1, chunks); ++q)
    sort.source[offset[sort.key[q]]++] = std::uint32_t(q);
}

// Inside the sort's parallel region: the calling thread's share of sorted rows
// of `blocks` consecutive blocks of n values, gathered into the same rows of
// a scratch of `blocks` x n values...
template <typename T>
void gather_own_rows(const T* data, std::size_t blocks, std::size_t n, const std::uint32_t* source, T* scratch) {
  const auto [first, last] = thread_share(n);
  for (std::size_t b = 0; b < blocks; ++b)
    for (std::size_t r = first; r < last; ++r) scratch[b * n + r] = data[b * n + source[r]];
}

// ... and, once every thread has gathered (a barrier), copied back. The next
// gather writes only the thread's own scratch rows, so one barrier per
// gather suffices.
template <typename T>
void copy_own_rows_back(T* data, std::size_t blocks, std::size_t n, const T* scratch) {
  const auto [first, last] = thread_share(n);
  if (last == first) return;
  for (std::size_t b = 0; b < blocks; ++b)
    std::memcpy(data + b * n + first, scratch + b * n + first, (last - first) * sizeof(T));
}

// The particle arrays one block at a time, the ids into the keys (no longer
// needed): a block's scratch (N floats) stays in the cache until it is copied
// back, which three blocks at a time did not (the sort was 0.5 ms slower on
// one thread), and the barriers between blocks are StageTeam's, cheap.
void gather_particles(Particles& p, const std::uint32_t* source, float* scratch, std::uint32_t* key_scratch,
                      StageTeam& team) {
  const std::size_t n = p.count;
  const auto gather = [&](auto* block, auto* into) {
    gather_own_rows(block, 1, n, source, into);
    team.wait();
    copy_own_rows_back(block, 1, n, into);
  };
  for (int a = 0; a < 3; ++a) gather(p.pos(a), scratch);
  for (int a = 0; a < 3; ++a) gather(p.vel(a), scratch);
  if (!p.affine.empty())
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) gather(p.c(a, b), scratch);
  gather(p.id.data(), key_scratch);
}

// A tile grown by kSlabSlack cells: sort coordinates [lo, hi) on the slab
// axis, [row_lo, row_hi) on the band axis.
struct CellWindow {
  float inv_h;
  int extent, rows, lo, hi, row_lo, row_hi;
};

// Whether the sort cells of particles [begin, end) all lie in the window: an
// integer or over the range, which GCC vectorises (the AVX2 clone 8 lanes).
FLIPBENCH_KERNEL bool all_inside(const float* x, const float* y, std::size_t begin, std::size_t end,
                                 const CellWindow w) {
  int outside = 0;
  for (std::size_t q = begin; q < end; ++q) {
    const int c = sort_cell_coordinate(x[q], w.inv_h, w.extent), r = sort_cell_coordinate(y[q], w.inv_h, w.rows);
    outside |= int(c < w.lo) | int(c >= w.hi) | int(r < w.row_lo) | int(r >= w.row_hi);
  }
  return outside == 0;
}

}  // namespace

// Inside a parallel region (or on one thread): the team shares the tiles and
// sets `left` if some particle no longer lies within kSlabSlack cells of the
// tile (scatter.hpp) it was sorted into, along both tiled axes; no barrier at
// the end. A logical or: the same in any order.
void check_sorted_slabs_in_team(const State& s, std::atomic<bool>& left) {
  const CellSort& sort = s.sort;
  const int axis = sort.slab_axis, extent = s.cells.extent(axis);
  const int band_axis = sort.key_axes[1], rows = s.cells.extent(band_axis);
  const int bands = band_count(s), t = sort.slab_thickness;
  const float* x = s.particles.pos(axis);
  const float* y = s.particles.pos(band_axis);
  const int tiles = sort.slab_count * bands;
#pragma omp for schedule(dynamic, 1) nowait
  for (int tile = 0; tile < tiles; ++tile) {
    if (left.load(std::memory_order_relaxed)) continue;  // the answer is known
    const int slab = tile / bands, band = tile % bands;
    const int first = slab * t, last = std::min(extent, first + t);
    const int first_row = bands > 1 ? band * t : 0;
    const int last_row = bands > 1 ? std::min(rows, first_row + t) : rows;
    const CellWindow window{s.inv_h, extent, rows, first - kSlabSlack, last + kSlabSlack,
                            first_row - kSlabSlack, last_row + kSlabSlack};
    bool inside = true;
    for_each_tile_range(s, slab, band, bands, [&](std::size_t begin, std::size_t end) {
      inside = inside && all_inside(x, y, begin, end, window);
    });
    if (!inside) left.store(true, std::memory_order_relaxed);
  }
}

bool particles_stay_in_sorted_slabs(const State& s) {
  if (!s.sort.valid) return false;
  std::atomic<bool> left{false};
#pragma omp parallel num_threads(s.threads) if (worth_a_region(s.threads, s.particles.count))
  check_sorted_slabs_in_team(s, left);
  return !left.load();
}

// Before the sort's team starts: buffers sized, the chunk count chosen.
void begin_sort(State& s, SortPass& pass) {
  CellSort& sort = s.sort;
  const std::size_t n = s.particles.count, keys = s.cells.size();
  pass.chunks = n >= kMinParallelItems ? kChunks : 1;
  sort.key.resize(n);
  sort.source.resize(n);
  sort.scratch.resize(n);
  sort.histogram.resize(keys * std::size_t(pass.chunks));
  pass.block_total.fill(0);
  pass.chunk_speed2.fill(0.0);
}

// Inside a parallel region (or on one thread): keys and histograms per chunk,
// the prefix sum per key block, the sorted rows per chunk, then the gathers of
// the particle arrays (StageTeam barriers: four, then one per particle array).
// The last array's copy back is not waited for: the caller's next barrier ends it.
void sort_in_team(State& s, SortPass& pass, StageTeam& team) {
  CellSort& sort = s.sort;
  Particles& p = s.particles;
  const std::size_t n = p.count, keys = s.cells.size();
  const int chunks = pass.chunks;
#pragma omp for schedule(dynamic, 1) nowait
  for (int c = 0; c < chunks; ++c) {
    count_chunk(s, c, chunks);
    pass.chunk_speed2[std::size_t(c)] = chunk_max_speed2(p, c, chunks);
  }
  team.wait();
#pragma omp for schedule(static) nowait
  for (std::size_t b = 0; b < kPrefixBlocks; ++b) pass.block_total[b] = key_block_total(sort, keys, b, chunks);
  team.wait();
  // Each block adds up the totals before it itself (no serial step, no barrier).
#pragma omp for schedule(static) nowait
  for (std::size_t b = 0; b < kPrefixBlocks; ++b) {
    std::uint32_t start = 0;
    for (std::size_t e = 0; e < b; ++e) start += pass.block_total[e];
    key_block_offsets(sort, keys, b, chunks, start);
    if (b + 1 == kPrefixBlocks) sort.bucket_start[keys] = std::uint32_t(n);  // the end entry
  }
  team.wait();
#pragma omp for schedule(dynamic, 1) nowait
  for (int c = 0; c < chunks; ++c) place_chunk(sort, n, keys, c, chunks);
  team.wait();
  gather_particles(p, sort.source.data(), sort.scratch.data(), sort.key.data(), team);
}

// After the team: the largest speed, from the chunks' squares.
void end_sort(State& s, const SortPass& pass) {
  CellSort& sort = s.sort;
  // sqrt is monotone: the root of the largest square is the largest speed, bit
  // for bit (max_particle_speed, solver.cpp, takes the roots first).
  double speed2 = 0.0;
  for (int c = 0; c < pass.chunks; ++c) speed2 = max_keeping_nan(speed2, pass.chunk_speed2[std::size_t(c)]);
  sort.max_speed = std::sqrt(speed2);
  sort.max_speed_current = true;
  s.grid_velocity_at_particle_valid = false;  // rows moved
  sort.valid = true;
}

// The sort in a parallel region of its own (density_estimate_stage runs it in
// the classification's and splat's region instead).
void sort_particles_by_cell(State& s) {
  SortPass pass;
  begin_sort(s, pass);
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (s.threads > 1 && s.particles.count >= kMinParallelItems)
  sort_in_team(s, pass, team);
  end_sort(s, pass);
}

}  // namespace flipcore
