// Runs its scope at a given OpenMP thread count and restores the previous one after (a no-op
// without OpenMP).
#pragma once

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dem::test {

class ScopedThreadCount {
 public:
  explicit ScopedThreadCount(int threads) {
#ifdef _OPENMP
    before_ = omp_get_max_threads();
    omp_set_num_threads(threads);
#else
    (void)threads;
#endif
  }
  ~ScopedThreadCount() {
#ifdef _OPENMP
    omp_set_num_threads(before_);
#endif
  }
  ScopedThreadCount(const ScopedThreadCount&) = delete;
  ScopedThreadCount& operator=(const ScopedThreadCount&) = delete;

 private:
  int before_ = 1;
};

// Runs its scope on one OpenMP thread. For the two-particle scenes, whose thousands of tiny steps
// would otherwise be dominated by fork-join time (and on a busy machine by descheduled spinning
// threads); the dense-packing tests keep the suite's thread count.
struct SingleThreaded : ScopedThreadCount {
  SingleThreaded() : ScopedThreadCount(1) {}
};

}  // namespace dem::test
