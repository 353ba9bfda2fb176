// The SIMD lanes against the scalar loop on the same pairs of a sheared dense packing, 2D and 3D,
// equal and mixed radii: the touch scan on lanes must give the scalar scan's hits, separations,
// history handles and freed pool entries bit for bit (the same operations in the same order), and
// |r12|^2 to the last bits (the compiler fuses its multiply-adds its own way in each), over blocks
// whose ends leave idle lanes; the law on lanes must give each contact's
// force, torques and new u_t within rounding of the scalar law's (a lane mixed up with another
// contact's is off by the force itself). Only where the build has lanes (contact_lanes.hpp).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "kernel/contact_lanes.hpp"
#include "kernel/law_stage.hpp"
#include "kernel/models/lammps_law.hpp"
#include "kernel/simulation.hpp"
#include "kernel/touch_scan.hpp"
#include "scenes/packings.hpp"

using namespace dem;

namespace {

// 8 x 8 (x 6) spheres at 0.97 d, run a little so that contacts carry history, then every particle
// nudged so that some contacts end (the scan frees their handles) and others begin.
template <int Dim>
Simulation<Dim> nudged_packing(bool polydisperse) {
  SimulationSettings s;
  s.contact = contact_preset("lammps-chute-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  const int ny = Dim == 3 ? 6 : 1;
  Simulation<Dim> sim(scenes::jittered_lattice<Dim>(8, ny, 8, 0.97, 0.05, true, 7, polydisperse),
                      PeriodicBox(8 * 0.97, 6 * 0.97), s);
  sim.run(200);
  std::mt19937_64 random(11);
  std::uniform_real_distribution<double> nudge(-0.02, 0.02);
  ParticleColumns<Dim>& p = sim.particles();
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.pos_x[i] += nudge(random);
    p.pos_z[i] += nudge(random);
    if constexpr (Dim == 3) p.pos_y[i] += nudge(random);
  }
  return sim;
}

struct Recorded {
  std::vector<std::size_t> pair;
  std::vector<double> values;  // force, torque_i, torque_j, u_t per contact
};

struct Recorder {
  Recorded* out;
  void operator()(std::size_t c, ParticleIndex, ParticleIndex, const Vec3& u_t, const ContactResult& r) const {
    out->pair.push_back(c);
    for (const Vec3& v : {r.force_i, r.torque_i, r.torque_j, u_t}) out->values.insert(out->values.end(), {v.x, v.y, v.z});
  }
};

template <int Dim>
void check_lanes(bool polydisperse) {
  Simulation<Dim> sim = nudged_packing<Dim>(polydisperse);
  ContactTable& table = sim.contacts();
  const PeriodicBox box = sim.box();
  PairLoopColumns lanes(sim.particles(), table), scalar = lanes;
  std::vector<std::uint32_t> history_lanes = table.history, history_scalar = table.history;
  lanes.history = history_lanes.data();
  scalar.history = history_scalar.data();
  std::vector<std::uint32_t> freed_lanes, freed_scalar;
  TouchingBlock hits_lanes, hits_scalar;
  LammpsLaw<ForceShape::hertz, true, false> law;
  law.k_n = 2e5;
  law.k_t = 2.0 / 7.0 * law.k_n;
  law.gamma_n = 50.0;
  law.mu = 0.5;
  std::size_t touching = 0, ended = 0;
  double largest = 0.0, worst = 0.0, worst_dist_sq = 0.0;
  // Blocks of a length that is no multiple of 4 or 8, so most end with idle lanes.
  constexpr std::size_t k_block = 1021;
  for (std::size_t t = 0; t < table.chunks(); ++t) {
    const IndexRange chunk = table.plan.chunk(t);
    for (std::size_t block = chunk.begin; block < chunk.end; block += k_block) {
      const std::size_t end = std::min(block + k_block, chunk.end);
      scan_touching<Dim, true>(lanes, box, freed_lanes, block, end, hits_lanes);
      scan_touching_scalar<Dim, true, false>(scalar, box, freed_scalar, block, end, hits_scalar, nullptr);
      REQUIRE(hits_lanes.count == hits_scalar.count);
      const std::size_t n = hits_scalar.count;
      CHECK(std::memcmp(hits_lanes.slot, hits_scalar.slot, n * sizeof(std::uint32_t)) == 0);
      for (const auto column : {&TouchingBlock::r_x, &TouchingBlock::r_y, &TouchingBlock::r_z})
        if (Dim == 3 || column != &TouchingBlock::r_y)  // disks: no y is stored
          CHECK(std::memcmp(hits_lanes.*column, hits_scalar.*column, n * sizeof(double)) == 0);
      // |r12|^2: the same sum in the same order, but the compiler may fuse its multiplies and adds
      // differently in vector and scalar code, so to the last bit only.
      for (std::size_t m = 0; m < n; ++m)
        worst_dist_sq = std::max(worst_dist_sq, std::abs(hits_lanes.dist_sq[m] - hits_scalar.dist_sq[m]) / hits_scalar.dist_sq[m]);
      touching += n;
      Recorded on_lanes, on_scalar;
      Recorder store_lanes{&on_lanes}, store_scalar{&on_scalar};
      law_on_hits<Dim, decltype(law), true>(scalar, block, hits_scalar, table.pools[t], law, 1e-4, store_lanes);
      law_on_hits_scalar<Dim, decltype(law), true>(scalar, block, hits_scalar, table.pools[t], law, 1e-4, store_scalar);
      REQUIRE(on_lanes.pair == on_scalar.pair);
      for (std::size_t k = 0; k < on_scalar.values.size(); ++k) {
        largest = std::max(largest, std::abs(on_scalar.values[k]));
        worst = std::max(worst, std::abs(on_lanes.values[k] - on_scalar.values[k]));
      }
    }
  }
  CHECK(history_lanes == history_scalar);
  CHECK(freed_lanes == freed_scalar);
  ended = freed_scalar.size();
  MESSAGE("dim " << Dim << (polydisperse ? ", mixed radii" : ", equal radii") << ": " << table.size() << " pairs, "
                 << touching << " touching, " << ended << " contacts ended; |r12|^2 on lanes - scalar: "
                 << worst_dist_sq << " relative; law on lanes - scalar: " << worst << " (the largest value "
                 << largest << ")");
  CHECK(touching > table.size() / 10);  // the scene has contacts to compare
  CHECK(ended > 0);                     // and contacts whose handles the scan frees
  CHECK(worst_dist_sq <= 4.0 * std::numeric_limits<double>::epsilon());
  CHECK(worst <= 1e-13 * largest);
}

}  // namespace

TEST_CASE("the touch scan and the law on lanes equal the scalar loop") {
#ifdef DEM_CONTACT_LANES
  MESSAGE("lanes: " << DEM_CONTACT_LANES << " doubles");
  check_lanes<3>(false);
  check_lanes<3>(true);
  check_lanes<2>(false);
  check_lanes<2>(true);
#else
  MESSAGE("this build has no SIMD lanes: nothing to compare");
#endif
}
