// The MIC(0) sweeps (mic0.cpp): the interleaved row schedule gives the plain
// sequential sweep's bits on irregular masks, on one thread and pipelined on
// two and three; its every dependency, and for several parts every hand-over
// between their bands, is checked on the coupling graph; a schedule or a
// hand-over that breaks one is caught.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "mic0.hpp"
#include "poisson.hpp"

namespace flipcore {
namespace {

std::uint32_t next(std::uint32_t& seed) {
  seed = seed * 1664525u + 1013904223u;
  return seed >> 8;
}

// A 13 x 11 x 10 box with: holes (about one cell in six), rows cut ragged at
// pseudo-random x, single-cell rows, an empty row, an empty plane (z = 4) and
// a plane with one unknown (z = 6); some faces between two unknowns closed
// (both sides' bits), so that couplings are missing inside rows too. The
// outermost cells are never unknowns' neighbours across the box (no coupling
// leaves the box, as in the solver's systems).
void fill_irregular(PoissonWorkspace& ws, std::uint32_t seed) {
  const Dims d{13, 11, 10};
  ws.reset(d, 0.0);
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j) {
      const int row_end = 3 + int(next(seed) % std::uint32_t(d.nx - 3));  // ragged
      const bool single = next(seed) % 7 == 0;
      const int single_at = 4 + int(next(seed) % 2);
      for (int i = 0; i < d.nx; ++i) {
        bool fluid = i < row_end && next(seed) % 6 != 0;
        if (single) fluid = i == single_at;
        if (k == 4 || (j == 5 && k == 2)) fluid = false;
        if (k == 6) fluid = i == 6 && j == 6;
        const std::size_t c = d.index(i, j, k);
        ws.unknown[c] = fluid ? 1 : 0;
        ws.b[c] = double(next(seed)) / double(1u << 24) - 0.5;
      }
    }
  for (int k = 0; k < d.nz; ++k)
    for (int j = 0; j < d.ny; ++j)
      for (int i = 0; i < d.nx; ++i) {
        const int at[3] = {i, j, k}, n[3] = {d.nx, d.ny, d.nz};
        const std::size_t c = d.index(i, j, k);
        for (int a = 0; a < 3; ++a) {
          if (at[a] + 1 >= n[a]) continue;
          // The face between c and its upper neighbour: open unless closed here.
          if (next(seed) % 9 == 0) continue;
          ws.open[c] |= neighbour_bit(a, 1);
          ws.open[c + std::size_t(d.stride(a))] |= neighbour_bit(a, 0);
        }
      }
  ws.finalize(1);
}

// The irregular system of `seed`, factored, with the CG vectors an
// application reads and writes pseudo-random from `vectors` (w holds "A z of
// the previous application", which the forward sweep overwrites).
void prepare(PoissonWorkspace& ws, std::uint32_t seed, std::uint32_t vectors) {
  fill_irregular(ws, seed);
  build_incomplete_cholesky(ws, kMicTau);
  const std::size_t m = ws.cells.size();
  for (std::vector<double>* v : {&ws.r, &ws.z, &ws.s, &ws.q, &ws.w, &ws.xc})
    for (std::size_t i = 0; i < m; ++i) (*v)[i] = double(next(vectors)) / double(1u << 23) - 1.0;
}

// The reference: the update on every unknown, then both sweeps over the
// unknowns in index order, written out here from the preconditioner's formula.
void sequential_application(PoissonWorkspace& ws, const CgUpdate* update) {
  const std::size_t m = ws.cells.size();
  if (update) apply_cg_update(ws, *update, 0, m);
  const std::int32_t* nb = ws.neighbours.data();
  const double* p = ws.precon.data();
  double *w = ws.w.data(), *z = ws.z.data();
  for (std::size_t i = 0; i < m; ++i) {
    const std::int32_t* k = nb + 6 * i;
    w[i] = (ws.r[i] + p[k[0]] * w[k[0]] + p[k[2]] * w[k[2]] + p[k[4]] * w[k[4]]) * p[i];
  }
  for (std::size_t i = m; i-- > 0;) {
    const std::int32_t* k = nb + 6 * i;
    z[i] = (w[i] + p[i] * (z[k[1]] + z[k[3]] + z[k[5]])) * p[i];
  }
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

using Group = std::vector<std::pair<std::uint32_t, std::uint32_t>>;  // rows [begin, end)

std::vector<Group> groups_of(const PoissonWorkspace& ws) {
  std::vector<Group> out;
  for (std::size_t g = 0; g + 1 < ws.sweep_groups.size(); ++g) {
    Group rows;
    for (std::uint32_t r = ws.sweep_groups[g]; r < ws.sweep_groups[g + 1]; ++r)
      rows.emplace_back(ws.sweep_rows[2 * r], ws.sweep_rows[2 * r + 1]);
    out.push_back(rows);
  }
  return out;
}

void set_groups(PoissonWorkspace& ws, const std::vector<Group>& groups) {
  ws.sweep_rows.clear();
  ws.sweep_groups.clear();
  for (const Group& g : groups) {
    ws.sweep_groups.push_back(std::uint32_t(ws.sweep_rows.size() / 2));
    for (const auto& [begin, end] : g) {
      ws.sweep_rows.push_back(begin);
      ws.sweep_rows.push_back(end);
    }
  }
  ws.sweep_groups.push_back(std::uint32_t(ws.sweep_rows.size() / 2));
}

// Empty when the schedule, its groups taken in storage order (for several
// parts, part by part), is sound: every unknown in exactly one row, each row
// one box row's unknowns, at most kSweepLanes rows a group (a wavefront step
// may have none), and every coupled lower neighbour of an unknown (the
// forward sweep's inputs; the backward sweep reads the upper ones in the
// reversed order) in an earlier group, or earlier in the same row. That is
// the one-part sweep's order and the interleaved factor's.
std::string schedule_error(const PoissonWorkspace& ws) {
  const std::size_t m = ws.cells.size(), nx = std::size_t(ws.dims.nx);
  std::vector<long> group(m, -1), row(m, -1);
  long rows = 0;
  const std::vector<Group> groups = groups_of(ws);
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (groups[g].size() > std::size_t(kSweepLanes)) return "group size";
    for (const auto& [begin, end] : groups[g]) {
      if (begin >= end || end > m) return "row bounds";
      for (std::uint32_t i = begin; i < end; ++i) {
        if (group[i] >= 0) return "unknown scheduled twice";
        if (ws.cells[i] / nx != ws.cells[begin] / nx) return "row spans two box rows";
        group[i] = long(g);
        row[i] = rows;
      }
      if (begin > 0 && ws.cells[begin - 1] / nx == ws.cells[begin] / nx) return "row starts mid box row";
      if (end < m && ws.cells[end] / nx == ws.cells[begin] / nx) return "row ends mid box row";
      ++rows;
    }
  }
  for (std::size_t i = 0; i < m; ++i) {
    if (group[i] < 0) return "unknown not scheduled";
    for (int a = 0; a < 3; ++a) {
      const std::size_t n = std::size_t(ws.neighbours[6 * i + 2 * a]);
      if (n == m) continue;
      const bool before = group[n] < group[i] || (row[n] == row[i] && n < i);
      if (!before) return "dependency broken";
    }
  }
  return "";
}

// Where the schedule sweeps each unknown: its part, block and wavefront step,
// decoded from the layout (each block's h + kSweepLanes - 1 groups after the
// block before's, h + lanes - 1 of them used); empty when the layout holds.
struct Placement {
  std::vector<int> part, step;
  std::vector<long> block;
};

std::string place_unknowns(const PoissonWorkspace& ws, int parts, long blocks, Placement& at) {
  const std::size_t m = ws.cells.size();
  at.part.assign(m, -1);
  at.step.assign(m, -1);
  at.block.assign(m, -1);
  for (int t = 0; t < parts; ++t) {
    const int h = ws.part_rows[std::size_t(t) + 1] - ws.part_rows[std::size_t(t)];
    std::size_t g = ws.sweep_part_groups[std::size_t(t)];
    for (long block = 0; block < blocks; ++block) {
      g = ws.sweep_part_groups[std::size_t(t)] + std::size_t(block) * std::size_t(h + kSweepLanes - 1);
      const int lanes = std::min<int>(kSweepLanes, ws.dims.nz - int(block) * kSweepLanes);
      for (int step = 0; step < h + lanes - 1; ++step, ++g) {
        if (g + 1 >= ws.sweep_groups.size()) return "groups missing";
        for (std::uint32_t r = ws.sweep_groups[g]; r < ws.sweep_groups[g + 1]; ++r)
          for (std::uint32_t i = ws.sweep_rows[2 * r]; i < ws.sweep_rows[2 * r + 1]; ++i) {
            if (at.part[i] >= 0) return "unknown scheduled twice";
            at.part[i] = t;
            at.block[i] = block;
            at.step[i] = step;
          }
      }
    }
    if (g != ws.sweep_part_groups[std::size_t(t) + 1]) return "part's groups do not follow the layout";
  }
  for (std::size_t i = 0; i < m; ++i)
    if (at.part[i] < 0) return "unknown not scheduled";
  return "";
}

// Empty when the pipelined parts' hand-over (SweepHandover, as
// precondition_part uses it, or a test's variant of it) is sound for
// `applications` applications in a row: each part's counts grow strictly
// along its sweeps; every wait target is reached by the waited-for part
// within the same application (no deadlock); and an unknown that reads a
// coupled neighbour in another band (forward: the -y one, which must lie in
// the band below; backward: the +y one, in the band above) comes after a wait
// whose target is at or beyond the count that neighbour's part publishes once
// it has swept it.
template <class Handover = SweepHandover>
std::string handover_error(const PoissonWorkspace& ws, int parts, long applications) {
  const std::size_t m = ws.cells.size();
  const Handover handover(ws.dims);
  const int nz = ws.dims.nz;
  const auto rows_of = [&](int t) { return ws.part_rows[std::size_t(t) + 1] - ws.part_rows[std::size_t(t)]; };
  const auto lanes_of = [&](long block) { return std::min<int>(kSweepLanes, nz - int(block) * kSweepLanes); };
  Placement placed;
  const std::string layout = place_unknowns(ws, parts, handover.blocks, placed);
  if (!layout.empty()) return layout;
  const std::vector<int>& part = placed.part;
  const std::vector<int>& step_of = placed.step;
  const std::vector<long>& block_of = placed.block;
  // Each part's last forward and backward count (both start at 0).
  std::vector<long> forward_last(std::size_t(parts), 0), backward_last(std::size_t(parts), 0);
  for (long sweep = 0; sweep < applications; ++sweep)
    for (int t = 0; t < parts; ++t) {
      const int h = rows_of(t);
      const int h_below = t > 0 ? rows_of(t - 1) : 0, h_above = t + 1 < parts ? rows_of(t + 1) : 0;
      // The count reached so far through the part's waits, per block and step.
      std::vector<long> forward_sure(std::size_t(handover.blocks) * std::size_t(h + kSweepLanes), 0);
      std::vector<long> backward_sure(forward_sure.size(), 0);
      const auto at = [&](long block, int step) {
        return std::size_t(block) * std::size_t(h + kSweepLanes) + std::size_t(step);
      };
      long sure = 0;
      long& last_forward = forward_last[std::size_t(t)];
      for (long block = 0; block < handover.blocks; ++block)
        for (int step = 0; step < h + lanes_of(block) - 1; ++step) {
          const long target = handover.forward_wait(sweep, block, step, lanes_of(block), h_below);
          if (target > 0) {
            if (t == 0) return "the lowest part waits";
            const long last_block = handover.blocks - 1;
            const long below_end = handover.forward_count(sweep, last_block, rows_of(t - 1) + lanes_of(last_block) - 2);
            if (target > below_end) return "forward wait never reached";
            sure = std::max(sure, target);
          }
          forward_sure[at(block, step)] = sure;
          const long count = handover.forward_count(sweep, block, step);
          if (count <= last_forward) return "forward counts do not grow";
          last_forward = count;
        }
      sure = 0;
      long& last_backward = backward_last[std::size_t(t)];
      for (long back = 0; back < handover.blocks; ++back) {
        const long block = handover.blocks - 1 - back;
        const int steps = h + lanes_of(block) - 1;
        for (int step = steps; step-- > 0;) {
          const long target = handover.backward_wait(sweep, back, step, h, lanes_of(block), h_above);
          if (target > 0) {
            if (t + 1 == parts) return "the highest part waits";
            const long above_end =
                handover.backward_count(sweep, handover.blocks - 1, rows_of(t + 1) + lanes_of(0) - 1, 0);
            if (target > above_end) return "backward wait never reached";
            sure = std::max(sure, target);
          }
          backward_sure[at(block, step)] = sure;
          const long count = handover.backward_count(sweep, back, steps, step);
          if (count <= last_backward) return "backward counts do not grow";
          last_backward = count;
        }
      }
      for (std::size_t i = 0; i < m; ++i) {
        if (part[i] != t) continue;
        for (int upper = 0; upper < 2; ++upper)
          for (int a = 0; a < 3; ++a) {
            const std::size_t n = std::size_t(ws.neighbours[6 * i + 2 * a + upper]);
            if (n == m || part[n] == t) continue;
            if (a != 1 || part[n] != t + (upper ? 1 : -1)) return "reads a band that it does not wait for";
            const int h_n = rows_of(part[n]);
            const long block = block_of[n];
            const long back = handover.blocks - 1 - block;
            const long published = upper ? handover.backward_count(sweep, back, h_n + lanes_of(block) - 1, step_of[n])
                                         : handover.forward_count(sweep, block, step_of[n]);
            const long waited = (upper ? backward_sure : forward_sure)[at(block_of[i], step_of[i])];
            if (published > waited)
              return upper ? "backward reads a row not yet handed over" : "forward reads a row not yet handed over";
          }
      }
    }
  return "";
}

TEST(SweepSchedule, InterleavedSweepsGiveTheSequentialBitsOnIrregularMasks) {
  for (std::uint32_t seed : {7u, 8u, 9u}) {
    PoissonWorkspace ws;
    prepare(ws, seed, 0u);
    ASSERT_GT(ws.cells.size(), 400u);
    plan_sweeps(ws, 1);
    EXPECT_EQ(schedule_error(ws), "");
    // The mask has what it promises: ragged and single-cell rows, groups of
    // every size up to kSweepLanes, and groups whose rows differ in length
    // (the tails of forward_rows / backward_rows).
    std::vector<int> sizes(kSweepLanes + 1, 0);
    int ragged = 0, single = 0;
    for (const Group& g : groups_of(ws)) {
      ++sizes[g.size()];
      std::uint32_t shortest = ~0u, longest = 0;
      for (const auto& [begin, end] : g) {
        shortest = std::min(shortest, end - begin);
        longest = std::max(longest, end - begin);
        single += end - begin == 1;
      }
      ragged += shortest != longest;
    }
    for (int n = 1; n <= kSweepLanes; ++n) EXPECT_GT(sizes[std::size_t(n)], 0) << n;
    EXPECT_GT(ragged, 10);
    EXPECT_GT(single, 5);
    for (const bool with_update : {false, true}) {
      const CgUpdate step{0.37, 0.61};
      PoissonWorkspace reference;
      prepare(ws, seed, seed + 100);
      prepare(reference, seed, seed + 100);
      plan_sweeps(ws, 1);
      sequential_application(reference, with_update ? &step : nullptr);
      precondition_part(ws, 0, 1, 0, with_update ? &step : nullptr);
      for (std::vector<double> PoissonWorkspace::*v :
           {&PoissonWorkspace::w, &PoissonWorkspace::z, &PoissonWorkspace::r, &PoissonWorkspace::s,
            &PoissonWorkspace::q, &PoissonWorkspace::xc})
        EXPECT_TRUE(same_bits(ws.*v, reference.*v)) << "seed " << seed << " update " << with_update;
    }
  }
}

// The pipelined sweeps of 2 and 3 parts (threads, each a band of y rows
// waiting on its neighbours' progress): their schedule and hand-over are
// sound on every mask (checked without threads, above), and they give the
// same bits, over three applications (the progress counters run on across
// them). Each run staggers the parts by a random few hundred microseconds
// before each application, so that over the runs each band is sometimes
// late, sometimes early against its neighbours.
TEST(SweepSchedule, PipelinedPartsGiveTheSequentialBits) {
  std::mt19937 random(12345u);
  for (const int parts : {2, 3}) {
    for (std::uint32_t seed : {7u, 8u, 9u}) {
      PoissonWorkspace ws;
      prepare(ws, seed, 5u);
      plan_sweeps(ws, parts);
      ASSERT_EQ(ws.part_rows.size(), std::size_t(parts) + 1);
      for (int t = 0; t < parts; ++t) EXPECT_LT(ws.part_rows[std::size_t(t)], ws.part_rows[std::size_t(t) + 1]);
      EXPECT_EQ(schedule_error(ws), "") << parts << " parts, seed " << seed;
      EXPECT_EQ(handover_error(ws, parts, 3), "") << parts << " parts, seed " << seed;
    }
    const CgUpdate step{0.37, 0.61};
    PoissonWorkspace reference;
    prepare(reference, 8u, 5u);
    for (long sweep = 0; sweep < 3; ++sweep) sequential_application(reference, &step);
    for (int run = 0; run < 20; ++run) {
      PoissonWorkspace ws;
      prepare(ws, 8u, 5u);
      plan_sweeps(ws, parts);
      for (long sweep = 0; sweep < 3; ++sweep) {
        std::vector<int> delay_us(static_cast<std::size_t>(parts));
        for (int& d : delay_us) d = int(random() % 400u);
        std::vector<std::thread> team;
        for (int t = 0; t < parts; ++t)
          team.emplace_back([&, t] {
            std::this_thread::sleep_for(std::chrono::microseconds(delay_us[std::size_t(t)]));
            precondition_part(ws, t, parts, sweep, &step);
          });
        for (std::thread& member : team) member.join();
      }
      for (std::vector<double> PoissonWorkspace::*v :
           {&PoissonWorkspace::w, &PoissonWorkspace::z, &PoissonWorkspace::r, &PoissonWorkspace::s,
            &PoissonWorkspace::q, &PoissonWorkspace::xc})
        EXPECT_TRUE(same_bits(ws.*v, reference.*v)) << parts << " parts, run " << run;
    }
  }
}

// The hand-over check can fail: a backward wait one step short (it lets a
// part sweep its band's last row of a plane before the band above has swept
// the row it reads), a forward wait one step short, a forward wait only in
// the first block, and a target that is never reached are each caught.
struct BackwardShort : SweepHandover {
  using SweepHandover::SweepHandover;
  long backward_wait(long sweep, long back, int step, int h, int lanes, int h_above) const {
    const long target = SweepHandover::backward_wait(sweep, back, step, h, lanes, h_above);
    return target > 0 ? target - 1 : 0;
  }
};
struct ForwardShort : SweepHandover {
  using SweepHandover::SweepHandover;
  long forward_wait(long sweep, long block, int step, int lanes, int h_below) const {
    const long target = SweepHandover::forward_wait(sweep, block, step, lanes, h_below);
    return target > 0 ? target - 1 : 0;
  }
};
struct ForwardFirstBlockOnly : SweepHandover {
  using SweepHandover::SweepHandover;
  long forward_wait(long sweep, long block, int step, int lanes, int h_below) const {
    return block == 0 ? SweepHandover::forward_wait(sweep, block, step, lanes, h_below) : 0;
  }
};
struct ForwardTooFar : SweepHandover {
  using SweepHandover::SweepHandover;
  long forward_wait(long sweep, long block, int step, int lanes, int h_below) const {
    const long target = SweepHandover::forward_wait(sweep, block, step, lanes, h_below);
    return target > 0 ? target + stride : 0;
  }
};

TEST(SweepSchedule, ABrokenHandoverIsCaught) {
  for (const int parts : {2, 3}) {
    PoissonWorkspace ws;
    prepare(ws, 8u, 5u);
    plan_sweeps(ws, parts);
    ASSERT_EQ(handover_error(ws, parts, 2), "");
    EXPECT_EQ(handover_error<BackwardShort>(ws, parts, 2), "backward reads a row not yet handed over") << parts;
    EXPECT_EQ(handover_error<ForwardShort>(ws, parts, 2), "forward reads a row not yet handed over") << parts;
    EXPECT_EQ(handover_error<ForwardFirstBlockOnly>(ws, parts, 2), "forward reads a row not yet handed over")
        << parts;
    EXPECT_EQ(handover_error<ForwardTooFar>(ws, parts, 2), "forward wait never reached") << parts;
  }
}

// The factor built in the schedule's order, rows interleaved, is the one
// built in index order, for any team's schedule and for MIC(0) and IC(0).
TEST(SweepSchedule, InterleavedFactorIsTheIndexOrderFactor) {
  for (std::uint32_t seed : {7u, 8u, 9u})
    for (const double tau : {kMicTau, 0.0})
      for (const int parts : {1, 2, 3}) {
        PoissonWorkspace ws;
        fill_irregular(ws, seed);
        build_incomplete_cholesky(ws, tau);
        const std::vector<double> in_order = ws.precon;
        std::fill(ws.precon.begin(), ws.precon.end(), 0.0);
        plan_sweeps(ws, parts);
        EXPECT_EQ(schedule_error(ws), "") << "seed " << seed << " parts " << parts;
        build_incomplete_cholesky_interleaved(ws, tau);
        EXPECT_TRUE(same_bits(ws.precon, in_order)) << "seed " << seed << " tau " << tau << " parts " << parts;
        // Not vacuous: the couplings change the factor from the diagonal's.
        std::size_t changed = 0;
        for (std::size_t i = 0; i < ws.cells.size(); ++i) changed += in_order[i] != 1.0 / std::sqrt(ws.diagonal[i]);
        EXPECT_GT(changed, ws.cells.size() / 2);
      }
}

// The check and the comparison above can fail: swapping the first two groups
// (the corner row, then the rows that read it) breaks a dependency, which the
// schedule check reports and which changes the forward result; moving a row
// into the group of the row it reads is caught too.
TEST(SweepSchedule, ABrokenDependencyIsCaught) {
  PoissonWorkspace ws, reference;
  prepare(ws, 7u, 3u);
  prepare(reference, 7u, 3u);
  plan_sweeps(ws, 1);
  ASSERT_EQ(schedule_error(ws), "");
  std::vector<Group> groups = groups_of(ws);
  ASSERT_GE(groups.size(), 3u);

  std::vector<Group> swapped = groups;
  std::swap(swapped[0], swapped[1]);
  set_groups(ws, swapped);
  EXPECT_EQ(schedule_error(ws), "dependency broken");
  sequential_application(reference, nullptr);
  precondition_part(ws, 0, 1, 0, nullptr);
  EXPECT_FALSE(same_bits(ws.w, reference.w));

  // The first group that reads a row of the one before it, merged into it.
  std::vector<Group> merged = groups;
  bool done = false;
  for (std::size_t g = 1; g < merged.size() && !done; ++g) {
    if (merged[g - 1].size() + merged[g].size() > std::size_t(kSweepLanes)) continue;
    merged[g - 1].insert(merged[g - 1].end(), merged[g].begin(), merged[g].end());
    merged.erase(merged.begin() + std::ptrdiff_t(g));
    done = true;
  }
  ASSERT_TRUE(done);
  set_groups(ws, merged);
  EXPECT_EQ(schedule_error(ws), "dependency broken");
}

// The schedule's capacity covers the whole box and any team on first use:
// planning a fuller system of the same box for three threads afterwards does
// not reallocate, nor do the progress counters for a smaller team later.
TEST(SweepSchedule, PlanningAgainKeepsItsCapacity) {
  PoissonWorkspace ws;
  fill_irregular(ws, 7u);
  plan_sweeps(ws, 1);
  const std::uint32_t* rows = ws.sweep_rows.data();
  const std::uint32_t* groups = ws.sweep_groups.data();
  const std::uint32_t* parts = ws.sweep_part_groups.data();
  ws.reset(ws.dims, 0.0);
  std::fill(ws.unknown.begin(), ws.unknown.end(), std::uint8_t(1));
  ws.finalize(1);
  plan_sweeps(ws, 3);
  EXPECT_EQ(ws.sweep_rows.data(), rows);
  EXPECT_EQ(ws.sweep_groups.data(), groups);
  EXPECT_EQ(ws.sweep_part_groups.data(), parts);
  const PoissonWorkspace::Progress* progress = ws.progress.get();
  plan_sweeps(ws, 1);
  EXPECT_EQ(ws.sweep_rows.size(), 2u * std::size_t(ws.dims.ny) * std::size_t(ws.dims.nz));
  EXPECT_EQ(schedule_error(ws), "");
  // The progress counters of the largest team so far serve any smaller one.
  plan_sweeps(ws, 2);
  EXPECT_EQ(ws.progress.get(), progress);
  EXPECT_EQ(ws.progress_parts, 3);
}

}  // namespace
}  // namespace flipcore
