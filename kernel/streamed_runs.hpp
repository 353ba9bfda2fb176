// Streamed integration in the force stage (DeferredScatter only): a particle's pairs all lie in
// rows at or below it, so once a thread's pair loop has passed a particle that only its chunk
// names, that particle's force is final; the thread integrates it right then, while its columns
// are still in cache, instead of in a second pass over all columns after the barrier. No later
// pair of any thread reads it: pairs of later rows name only later particles. The shared
// particles follow the barrier (force_accumulation.hpp).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "kernel/force_accumulation.hpp"
#include "kernel/primitives/thread_range.hpp"

namespace dem {

class StreamedRuns {
 public:
  // Pieces of at least this many slots (or the rest of a run) are integrated at a time.
  static constexpr std::size_t k_piece = 128;

  StreamedRuns(const std::vector<IndexRange>& runs, int t) : runs_(runs), t_(t) {}

  // Every particle below `done` has all its pairs done: integrates what of the runs is final.
  template <class AfterReduce>
  void below(std::size_t done, AfterReduce& after_reduce) {
    while (run_ < runs_.size()) {
      const IndexRange r = runs_[run_];
      const std::size_t b = std::max(next_, r.begin), e = std::min(r.end, done);
      if (e < r.end && (e <= b || e - b < k_piece)) return;
      in_reduce_blocks(t_, IndexRange{b, e}, after_reduce);
      next_ = e;
      if (e < r.end) return;
      ++run_;
    }
  }

 private:
  const std::vector<IndexRange>& runs_;
  const int t_;
  std::size_t run_ = 0, next_ = 0;
};

}  // namespace dem
