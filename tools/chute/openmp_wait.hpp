// How long an idle OpenMP thread spins at a barrier before it sleeps. libgomp's default (300 000
// spins of a pause instruction, milliseconds on cores where pause is slow) is right for a machine
// that runs nothing else; when another process holds a core, the spinning thread keeps that core
// from the thread everyone waits for, and a 2-thread run falls to a small fraction of a 1-thread
// one. A bounded spin outlasts every barrier wait of an idle machine (a few microseconds) and
// sleeps soon on a busy one.
//
// libgomp reads GOMP_SPINCOUNT and OMP_WAIT_POLICY once, when the library is loaded, before main:
// so a program that wants a bound re-executes itself once with it set. A user who sets either
// variable keeps that choice. So does one who binds threads (OMP_PROC_BIND other than false):
// libgomp has then already bound this thread to the first place, and the re-executed program
// would inherit that one CPU as its whole affinity mask, every thread on it.
#pragma once

#include <strings.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace dem {

inline constexpr const char* k_bounded_spin_count = "10000";

// OMP_PROC_BIND set to a policy (true, spread, close, primary, master or a list of them).
inline bool threads_are_bound() {
  const char* bind = std::getenv("OMP_PROC_BIND");
  if (bind == nullptr) return false;
  while (*bind == ' ') ++bind;
  return *bind != '\0' && strncasecmp(bind, "false", 5) != 0;
}

// Returns only if the environment already has a wait policy (or OpenMP is not libgomp's), or if
// the re-execution failed (then with a warning: the run goes on with libgomp's default).
inline void bound_openmp_spinning(char** argv) {
#if defined(_OPENMP) && defined(__GNUC__) && !defined(__clang__)
  if (std::getenv("OMP_WAIT_POLICY") != nullptr || std::getenv("GOMP_SPINCOUNT") != nullptr) return;
  if (threads_are_bound()) return;
  if (::setenv("GOMP_SPINCOUNT", k_bounded_spin_count, 1) != 0) return;
  ::execv("/proc/self/exe", argv);
  std::fprintf(stderr, "%s: warning: cannot re-execute with GOMP_SPINCOUNT=%s (%s); threads spin as libgomp's default\n",
               argv[0], k_bounded_spin_count, std::strerror(errno));
#else
  (void)argv;
#endif
}

}  // namespace dem
