// Stage 6: extend the face velocities two layers into air, so that particles
// near the surface read defined values (docs/method.md, "extrapolate").
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

#include "flipcore/stages.hpp"
#include "parallel.hpp"
#include "walls.hpp"

namespace flipcore {
namespace {

constexpr int kLayers = 2;

// A face a layer makes valid, and its value (the mean of its valid neighbours).
struct Update {
  std::size_t face;
  float value;
};

constexpr std::uint64_t kLowBits = 0x0101010101010101ull;  // bit 0 of each byte
static_assert((kFaceSolid & (kFaceSolid - 1)) == 0, "kFaceSolid is one bit");
constexpr int kSolidShift = __builtin_ctz(kFaceSolid);

inline std::uint64_t load8(const std::uint8_t* p) {
  std::uint64_t window;
  std::memcpy(&window, p, sizeof window);
  return window;
}

// Which of the inner faces f..f+7 the layer makes valid: byte b is 1 where
// face f + b is neither valid nor solid and has a valid neighbour along x, y
// or z (valid flags are 0 or 1; all 8-byte windows lie inside the array for
// an inner row).
inline std::uint64_t candidates8(const std::uint8_t* v, const std::uint8_t* flags, std::size_t f, std::ptrdiff_t sy,
                                 std::ptrdiff_t sz) {
  std::uint64_t any = 0;
  for (const std::ptrdiff_t offset : {std::ptrdiff_t(-1), std::ptrdiff_t(1), -sy, sy, -sz, sz})
    any |= load8(v + std::ptrdiff_t(f) + offset);
  const std::uint64_t solid = (load8(flags + f) >> kSolidShift) & kLowBits;
  return any & ~(load8(v + f) | solid) & kLowBits;
}

// The new faces of one layer, per z plane: each layer reads only the previous
// layer's values, so they are collected during the scan and written after it
// (no copy of the arrays). Kept per calling thread, each plane with room for
// all its faces: no step allocates.
using PlaneUpdates = std::vector<std::vector<Update>>;

PlaneUpdates& plane_updates(std::size_t planes, std::size_t plane_faces) {
  thread_local PlaneUpdates kept;
  if (kept.size() < planes) kept.resize(planes);
  for (std::vector<Update>& plane : kept) plane.reserve(plane_faces);
  return kept;
}

// Scans z plane k of component a for faces the next layer makes valid.
void scan_plane(const State& s, int a, int k, std::vector<Update>& found) {
  const Field<float>& u = s.velocity[a];
  const Dims d = u.dims;
  const Field<std::uint8_t>& valid = s.face_valid[a];
  const std::uint8_t* flags = s.face_flags[a].data.data();
  const std::ptrdiff_t sy = d.stride(1), sz = d.stride(2);
  found.clear();
  const std::uint8_t* v = valid.data.data();
  // An inner face (all six neighbours exist): count without branches.
  // Adding 0.0 for an invalid neighbour leaves the sum exact (it starts at
  // +0.0, so it is never -0.0).
  const auto inner_face = [&](std::size_t f) {
    const int count = v[f - 1] + v[f + 1] + v[f - sy] + v[f + sy] + v[f - sz] + v[f + sz];
    if (count == 0) return;
    double sum = 0.0;
    for (std::ptrdiff_t st : {std::ptrdiff_t(1), sy, sz}) {
      sum += v[f - st] ? double(u[f - st]) : 0.0;
      sum += v[f + st] ? double(u[f + st]) : 0.0;
    }
    found.push_back({f, float(sum / count)});
  };
  for (int j = 0; j < d.ny; ++j) {
    const bool inner_row = j > 0 && j + 1 < d.ny && k > 0 && k + 1 < d.nz;
    for (int i = 0; i < d.nx; ++i) {
      const std::size_t f = d.index(i, j, k);
      // Eight inner faces at a time: only those the test marks (most are
      // valid, solid or far from any valid face), in ascending order.
      if (inner_row && i > 0 && i + 8 < d.nx) {
        for (std::uint64_t marked = candidates8(v, flags, f, sy, sz); marked != 0; marked &= marked - 1)
          inner_face(f + std::size_t(__builtin_ctzll(marked) / 8));
        i += 7;
        continue;
      }
      if (valid[f] || (flags[f] & kFaceSolid)) continue;
      if (inner_row && i > 0 && i + 1 < d.nx) {
        inner_face(f);
        continue;
      }
      const int at[3] = {i, j, k};
      double sum = 0.0;
      int count = 0;
      for (int b = 0; b < 3; ++b) {
        const std::ptrdiff_t st = d.stride(b);
        if (at[b] > 0 && valid[f - st]) { sum += u[f - st]; ++count; }
        if (at[b] + 1 < d.extent(b) && valid[f + st]) { sum += u[f + st]; ++count; }
      }
      if (count > 0) found.push_back({f, float(sum / count)});
    }
  }
}

// The z planes of the three components as one list: plane p of the list is
// plane p - first[a] of component a, for first[a] <= p < first[a + 1].
struct PlaneList {
  std::size_t first[4];
  int component(std::size_t p) const { return p >= first[2] ? 2 : (p >= first[1] ? 1 : 0); }
};

// Inside the stage's parallel region: the valid flags, then each layer's scan
// and writes over the planes of all three components at once (they are
// independent), then (FLIP) u_old = u on the faces P2G did not sample, which
// gives them a FLIP increment of zero.
void extrapolate_in_team(State& s, const PlaneList& planes, PlaneUpdates& updates, StageTeam& team) {
  for (int a = 0; a < 3; ++a) {
    std::uint8_t* valid = s.face_valid[a].data.data();
    const std::uint8_t* flags = s.face_flags[a].data.data();
    team_for_nowait(s.velocity[a].size(), [&](std::size_t f) { valid[f] = (flags[f] & kFaceFluidAdjacent) ? 1 : 0; });
  }
  team.wait();
  for (int layer = 0; layer < kLayers; ++layer) {
    team_for(planes.first[3], team, [&](std::size_t p) {
      const int a = planes.component(p);
      scan_plane(s, a, int(p - planes.first[a]), updates[p]);
    });
    team_for(planes.first[3], team, [&](std::size_t p) {
      const int a = planes.component(p);
      float* u = s.velocity[a].data.data();
      std::uint8_t* valid = s.face_valid[a].data.data();
      for (const Update& update : updates[p]) {
        u[update.face] = update.value;
        valid[update.face] = 1;
      }
    });
  }
  if (s.config.transfer != Transfer::flip) return;
  // Only valid faces can need it: P2G left u = u_old = 0 on every face it did
  // not sample, and until here only fluid-adjacent faces (gravity, viscosity;
  // the pressure gradient, which is 0 between two cells off the fluid) and
  // this stage's layers changed u; all those are valid now. So the pass
  // tests eight valid flags at a time and reads the accumulators only there.
  for (int a = 0; a < 3; ++a) {
    const FaceAccumulator* acc = s.accumulator[a].data();
    const std::uint8_t* valid = s.face_valid[a].data.data();
    const float* u = s.velocity[a].data.data();
    float* old = s.velocity_old[a].data.data();
    const std::size_t n = s.velocity[a].size();
    team_for_nowait((n + 7) / 8, [&](std::size_t block) {
      const std::size_t first = 8 * block, end = std::min(n, first + 8);
      if (end - first == 8 && load8(valid + first) == 0) return;
      for (std::size_t f = first; f < end; ++f)
        if (valid[f] && !(acc[f].weight > 0.0)) old[f] = u[f];
    });
  }
}

}  // namespace

// One parallel region for the three components (each layer scans every face).
void extrapolate_velocity(State& s) {
  PlaneList planes{{0, 0, 0, 0}};
  std::size_t faces = 0, widest = 0;
  for (int a = 0; a < 3; ++a) {
    const Dims d = s.velocity[a].dims;
    if (s.face_valid[a].size() != d.size()) s.face_valid[a] = Field<std::uint8_t>(d, 0);
    planes.first[a + 1] = planes.first[a] + std::size_t(d.nz);
    faces += d.size();
    widest = std::max(widest, std::size_t(d.nx) * std::size_t(d.ny));
  }
  // A named reference: a lambda running on another thread would see that
  // thread's own (empty) thread_local.
  PlaneUpdates& updates = plane_updates(planes.first[3], widest);
  StageTeam team(s.threads);
#pragma omp parallel num_threads(s.threads) if (worth_a_region(s.threads, kLayers * faces))
  extrapolate_in_team(s, planes, updates, team);
  // No-slip obstacles: ghost values inside them for G2P and advection (walls.hpp).
  write_obstacle_ghosts(s, s.velocity);
  if (s.config.transfer == Transfer::flip) write_obstacle_ghosts(s, s.velocity_old);
}

}  // namespace flipcore
