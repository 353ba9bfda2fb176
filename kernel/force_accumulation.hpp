// How the pair loop's results reach the particles' force and torque columns: two policy types
// with one interface, chosen once per run like the law (force_stage.hpp).
//
//   DeferredScatter  each chunk adds both particles' shares of a contact into the columns, or
//                    defers them when a lower chunk names the particle too (deferred_shares.hpp);
//                    the particles no other chunk names are final as soon as the loop has passed
//                    their rows and are integrated then (k_streams). Fastest; the bits of one
//                    thread for any thread count and any cut between chunks.
//   GatherResults    each pair's result is stored; after the barrier each particle sums its pairs
//                    in pair order. The same bits as DeferredScatter for 72 B more per pair and a
//                    second pass: the plain reference the streamed, deferred path is checked
//                    against.
//
// Interface, per thread t of the force stage's parallel region:
//   Policy(columns, table, deferred_shares, t, threads)  before the pair loop
//   add(c, i, j, result)                         one contact's result, in pair order
//   end_loop()                                   after the loop, before the barrier
//   reduce_rest(after_reduce)                    after the barrier: what is left of this thread's
//                                                particles, reduced and handed to after_reduce
//                                                block by block in slot order
//   owned()                                      the slots this thread resets and integrates
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <type_traits>
#include <utility>
#include <vector>

#include "kernel/contact_table.hpp"
#include "kernel/deferred_shares.hpp"
#include "kernel/models/contact_kinematics.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "soa/particle_columns.hpp"

namespace dem {

// The run-time choice of policy.
enum class ForceAccumulation { scatter, gather };

// Blocks of slots reduced and integrated at a time, so the integration finds their forces in L1.
inline constexpr std::size_t k_reduce_block = 512;

// The force and torque columns, and the one place a contact's share is added to them. In 2D only
// x, z and the torque about y exist for the law; laws without torque add none.
template <int Dim, bool Torque>
struct ForceColumns {
  double* __restrict fx;
  double* __restrict fy;
  double* __restrict fz;
  double* __restrict tx;
  double* __restrict ty;
  double* __restrict tz;

  explicit ForceColumns(ParticleColumns<Dim>& p)
      : fx(p.force_x.data()), fy(p.force_y.data()), fz(p.force_z.data()), tx(p.torque_x.data()),
        ty(p.torque_y.data()), tz(p.torque_z.data()) {}

  [[gnu::always_inline]] void add(std::size_t q, double f_x, double f_y, double f_z, double t_x, double t_y,
                                  double t_z) const {
    fx[q] += f_x;
    fz[q] += f_z;
    if constexpr (Dim == 3) fy[q] += f_y;
    if constexpr (Torque) {
      ty[q] += t_y;
      if constexpr (Dim == 3) {
        tx[q] += t_x;
        tz[q] += t_z;
      }
    }
  }
};

// Calls after_reduce(t, block) for blocks of at most k_reduce_block slots covering `range`.
template <class AfterReduce>
void in_reduce_blocks(int t, IndexRange range, AfterReduce& after_reduce) {
  for (std::size_t from = range.begin; from < range.end; from += k_reduce_block)
    after_reduce(t, IndexRange{from, std::min(from + k_reduce_block, range.end)});
}

template <int Dim, bool Torque>
class DeferredScatter {
 public:
  static constexpr bool k_streams = true;
  static constexpr bool k_marks_new_contacts = false;

  DeferredScatter(ParticleColumns<Dim>& p, ContactTable& table, DeferredShares& shares, int t, int)
      : columns_(p), plan_(table.plan), shares_(shares), t_(t), first_chunk_(table.plan.first_chunk.data()),
        may_defer_(t > 0) {
    if (may_defer_) {
      std::swap(deferred_, shares_.chunks[t]);
      deferred_.clear();
      deferred_.reserve(plan_.deferred_sides[t]);  // rarely grows in the loop (sized at the partition)
    }
  }

  IndexRange owned() const { return plan_.owned(t_); }

  [[gnu::always_inline]] void add(std::size_t, ParticleIndex i, ParticleIndex j, const ContactResult& r) {
    add_share(i, r.force_i, r.torque_i);
    add_share(j, -r.force_i, r.torque_j);
  }

  void end_loop() {
    if (may_defer_) std::swap(shares_.chunks[t_], deferred_);
  }

  // The deferred shares of this thread's rest (which lies in [lo, hi), in slot order), in chunk
  // order and each chunk's pair order: the pair order of all shares. Then the rest is integrated.
  template <class AfterReduce>
  void reduce_rest(AfterReduce& after_reduce) const {
    const std::vector<IndexRange>& rest = plan_.deferred[t_];
    if (rest.empty()) return;
    const std::size_t lo = rest.front().begin, hi = rest.back().end;
    for (std::size_t k = 1; k < shares_.chunks.size(); ++k)
      for (const DeferredShare& d : shares_.chunks[k]) {
        if (d.slot < lo || d.slot >= hi) continue;
        columns_.add(d.slot, d.force[0], d.force[1], d.force[2], d.torque[0], d.torque[1], d.torque[2]);
      }
    for (const IndexRange& r : rest) in_reduce_blocks(t_, r, after_reduce);
  }

 private:
  // Into the columns if this is the lowest chunk naming the particle (no other thread writes that
  // particle's force in the loop), else deferred.
  [[gnu::always_inline]] void add_share(std::size_t q, const Vec3& f, const Vec3& tq) {
    if (may_defer_ && first_chunk_[q] != t_) {
      deferred_.push_back({static_cast<ParticleIndex>(q), {f.x, f.y, f.z}, {tq.x, tq.y, tq.z}});
      return;
    }
    columns_.add(q, f.x, f.y, f.z, tq.x, tq.y, tq.z);
  }

  ForceColumns<Dim, Torque> columns_;
  const ChunkPlan& plan_;
  DeferredShares& shares_;
  const int t_;
  const std::uint16_t* __restrict first_chunk_;
  const bool may_defer_;
  ShareBuffer deferred_;
};

template <int Dim, bool Torque>
class GatherResults {
 public:
  static constexpr bool k_streams = false;
  // The reduction sums the pairs marked touching, so a contact new in a first evaluation (which
  // keeps no history) is marked too; with u_t = 0 either way, the next step treats it the same.
  static constexpr bool k_marks_new_contacts = true;

  GatherResults(ParticleColumns<Dim>& p, ContactTable& table, DeferredShares&, int t, int threads)
      : p_(p), table_(table), own_(split_range(p.size(), threads, t)), t_(t) {}

  IndexRange owned() const { return own_; }

  [[gnu::always_inline]] void add(std::size_t c, ParticleIndex, ParticleIndex, const ContactResult& r) {
    table_.gather.pair_result[c] = r;
  }

  void end_loop() {}

  template <class AfterReduce>
  void reduce_rest(AfterReduce& after_reduce) const {
    for (std::size_t from = own_.begin; from < own_.end; from += k_reduce_block) {
      const IndexRange part{from, std::min(from + k_reduce_block, own_.end)};
      sum_pairs(part);
      after_reduce(t_, part);
    }
  }

 private:
  // Particle i adds its column's results (as pair_j, in rows below i), then its row's (as
  // pair_i): all its pairs in ascending pair order, whatever the thread count. That is the order
  // DeferredScatter adds them in, so the two give the same bits.
  void sum_pairs(IndexRange part) const {
    const GatherIndex& g = table_.gather;
    for (std::size_t i = part.begin; i < part.end; ++i) {
      Vec3 f{p_.force_x[i], p_.force_y[i], p_.force_z[i]}, tq{p_.torque_x[i], p_.torque_y[i], p_.torque_z[i]};
      for (std::uint32_t k = g.col_start[i]; k < g.col_start[i + 1]; ++k) {
        const std::uint32_t c = g.col_pairs[k];
        if (!table_.touching(c)) continue;
        f += -g.pair_result[c].force_i;  // as DeferredScatter adds it: the same bits as f - force_i
        tq += g.pair_result[c].torque_j;
      }
      for (std::uint32_t c = table_.row_start[i]; c < table_.row_start[i + 1]; ++c) {
        if (!table_.touching(c)) continue;
        f += g.pair_result[c].force_i;
        tq += g.pair_result[c].torque_i;
      }
      p_.force_x[i] = f.x;
      p_.force_z[i] = f.z;
      p_.torque_y[i] = tq.y;
      if constexpr (Dim == 3) {
        p_.force_y[i] = f.y;
        p_.torque_x[i] = tq.x;
        p_.torque_z[i] = tq.z;
      }
    }
  }

  ParticleColumns<Dim>& p_;
  ContactTable& table_;
  const IndexRange own_;
  const int t_;
};

// The policy type of a run-time choice.
template <ForceAccumulation Mode, int Dim, bool Torque>
using AccumulationPolicy =
    std::conditional_t<Mode == ForceAccumulation::scatter, DeferredScatter<Dim, Torque>, GatherResults<Dim, Torque>>;

}  // namespace dem
