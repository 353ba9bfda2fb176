// How long an idle OpenMP thread spins at a barrier before it sleeps. libgomp's default (300 000
// spins of a pause instruction, milliseconds on cores where pause is slow) is right for a machine
// that runs nothing else; when another process holds a core, the spinning thread keeps that core
// from the thread everyone waits for, and a 2-thread run falls to a small fraction of a 1-thread
// one. A bounded spin outlasts every barrier wait of an idle machine (a few microseconds) and
// sleeps soon on a busy one.
//
// libgomp reads GOMP_SPINCOUNT and OMP_WAIT_POLICY once, when the library is loaded, before main:
// so a program that wants a bound re-executes itself once with it set. A user who sets either
// variable keeps that choice. When threads are bound (OMP_PROC_BIND, or OMP_PLACES alone, which
// turns binding on), libgomp has already bound this thread to the first place; the re-executed
// program would inherit that one CPU as its whole affinity mask and run every thread there, so
// the mask is widened again to the CPUs of all places before the re-execution.
#pragma once

#include <sched.h>
#include <unistd.h>

#if defined(_OPENMP)
#include <omp.h>
#endif

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

namespace dem {

inline constexpr const char* k_bounded_spin_count = "10000";

#if defined(_OPENMP)
// This thread's affinity mask set to the CPUs of every OpenMP place (none: nothing to widen).
// False if the mask could not be set.
inline bool widen_to_all_places() {
  const int places = omp_get_num_places();
  if (places <= 0) return true;
  cpu_set_t cpus;
  CPU_ZERO(&cpus);
  for (int place = 0; place < places; ++place) {
    std::vector<int> ids(static_cast<std::size_t>(omp_get_place_num_procs(place)));
    omp_get_place_proc_ids(place, ids.data());
    for (const int id : ids)
      if (id >= 0 && id < CPU_SETSIZE) CPU_SET(id, &cpus);
  }
  return CPU_COUNT(&cpus) > 0 && ::sched_setaffinity(0, sizeof cpus, &cpus) == 0;
}
#endif

// Returns only if the environment already has a wait policy (or OpenMP is not libgomp's), if the
// affinity mask could not be widened, or if the re-execution failed (then with a warning: the run
// goes on with libgomp's default).
inline void bound_openmp_spinning(char** argv) {
#if defined(_OPENMP) && defined(__GNUC__) && !defined(__clang__)
  if (std::getenv("OMP_WAIT_POLICY") != nullptr || std::getenv("GOMP_SPINCOUNT") != nullptr) return;
  cpu_set_t bound;
  const bool have_bound = ::sched_getaffinity(0, sizeof bound, &bound) == 0;
  if (!have_bound || !widen_to_all_places()) {  // a re-executed program would keep the first place alone
    std::fprintf(stderr, "%s: warning: cannot widen the affinity mask to every OpenMP place; threads spin as "
                 "libgomp's default\n", argv[0]);
    return;
  }
  if (::setenv("GOMP_SPINCOUNT", k_bounded_spin_count, 1) == 0) ::execv("/proc/self/exe", argv);
  ::sched_setaffinity(0, sizeof bound, &bound);  // this thread's place again, as libgomp bound it
  ::unsetenv("GOMP_SPINCOUNT");
  std::fprintf(stderr, "%s: warning: cannot re-execute with GOMP_SPINCOUNT=%s (%s); threads spin as libgomp's default\n",
               argv[0], k_bounded_spin_count, std::strerror(errno));
#else
  (void)argv;
#endif
}

}  // namespace dem
