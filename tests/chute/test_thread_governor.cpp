// The thread governor's rule (tools/chute/thread_governor.hpp) on measured periods with known
// answers: a core held by another process sends a 2-thread run to 1 thread; a core found idle in
// two periods in a row brings it back, as does one held by niced processes; the run's own use never
// counts as another process's.
#include <doctest/doctest.h>

#include "tools/chute/thread_governor.hpp"

using dem::CoreUse;
using dem::next_team_size;

TEST_CASE("another process on one of two cores sends a 2-thread run to 1 thread") {
  int idle = 0;
  // `yes` on one core: the machine busy on both, the run using 1.2 cores of them.
  CHECK(next_team_size(2, 2, CoreUse{1.0, 2.0, 1.2, 2}, idle) == 1);
  // An idle machine: the run alone keeps both cores busy (threads spin at barriers).
  CHECK(next_team_size(2, 2, CoreUse{1.0, 1.98, 1.95, 2}, idle) == 2);
  // Background noise of a third of a core is not worth a thread.
  CHECK(next_team_size(2, 2, CoreUse{1.0, 2.0, 1.7, 2}, idle) == 2);
}

TEST_CASE("on 1 thread, a core idle for two periods in a row brings the full team back") {
  int idle = 0;
  const CoreUse free_core{1.0, 1.02, 1.0, 2};  // the run's one thread, and nothing else
  const CoreUse held_core{1.0, 2.0, 1.0, 2};   // the other core still busy elsewhere
  CHECK(next_team_size(1, 2, free_core, idle) == 1);
  CHECK(next_team_size(1, 2, held_core, idle) == 1);  // the count starts again
  CHECK(next_team_size(1, 2, free_core, idle) == 1);
  CHECK(next_team_size(1, 2, free_core, idle) == 2);
  // On 4 cores with 4 threads, 3 cores must be free to go back.
  idle = 0;
  const CoreUse two_free{1.0, 2.0, 1.0, 4};
  CHECK(next_team_size(1, 4, two_free, idle) == 1);
  CHECK(next_team_size(1, 4, two_free, idle) == 1);
}

TEST_CASE("on 1 thread, a core held by niced processes counts as free for the return") {
  int idle = 0;
  // The other core busy with a nice-19 study in the background: it yields when the run wants it.
  const CoreUse niced_core{1.0, 2.0, 1.0, 2, 1.0};
  CHECK(next_team_size(1, 2, niced_core, idle) == 1);
  CHECK(next_team_size(1, 2, niced_core, idle) == 2);
  // Held by a process at normal priority, it is not free (the held_core case above).
  idle = 0;
  const CoreUse normal_core{1.0, 2.0, 1.0, 2, 0.0};
  CHECK(next_team_size(1, 2, normal_core, idle) == 1);
  CHECK(next_team_size(1, 2, normal_core, idle) == 1);
  // On the full team niced time is a competitor like any other: a niced process that does not
  // yield (its session's autogroup at nice 0) sends the team back to 1 thread.
  CHECK(next_team_size(2, 2, CoreUse{1.0, 2.0, 1.2, 2, 0.8}, idle) == 1);
}

TEST_CASE("a niced run credits no niced time: its niced peers do not yield to it") {
  CHECK(dem::yielding_niced_time(0.9, false) == 0.9);
  CHECK(dem::yielding_niced_time(0.9, true) == 0.0);
  CHECK(dem::yielding_niced_time(-0.01, false) == 0.0);  // counters read a tick apart
}

TEST_CASE("after a return that did not last, going back asks for a longer idle spell") {
  int idle = 0;
  const CoreUse free_core{1.0, 1.02, 1.0, 2};
  for (int period = 1; period < 4; ++period) CHECK(next_team_size(1, 2, free_core, idle, 4) == 1);
  CHECK(next_team_size(1, 2, free_core, idle, 4) == 2);
}
