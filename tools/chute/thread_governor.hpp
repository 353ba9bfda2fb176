// Dropping to one thread while another process holds a core, and going back when it is free.
//
// A step of N threads meets at barriers several times; when another process runs on one of the
// cores, the thread that shares it is descheduled for whole time slices and every barrier waits
// for it: a 2-thread run falls far below a 1-thread one (waiting that sleeps instead of spinning
// only softens it). Results do not depend on the thread count (every particle sums its contact
// shares in pair order whatever the count), so the driver may change it between batches of steps.
//
// Every half second of wall time (the first time after 0.1 s) it compares the busy time of the
// cores it may run on (/proc/stat, its affinity mask) with its own CPU time (getrusage): when
// other processes used more than half a core, the next batches run on one thread; on one thread,
// when a whole core (less 10 %) stayed idle for two periods in a row (twice as many after each
// return that the next period undid), they run on the team size the run began with again. A core
// held by niced processes (nice > 0: a study in the background) counts as idle for the return,
// unless the run is niced itself (yielding_niced_time): such a process fills any core the run
// leaves free, and yields it when the run wants it back, where the scheduler lets it (autogroup
// scheduling compares sessions, so a niced job in a session whose autogroup nice is 0 does not
// yield: the return then lasts one period and the backoff grows).
// Each switch is said on stderr.
// DEM_FIXED_THREADS=1 in the environment turns this off.
#pragma once

#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dem {

struct CoreUse {
  double wall = 0.0;    // seconds of the period
  double busy = 0.0;    // core-seconds the whole machine was busy
  double ours = 0.0;    // core-seconds this process used
  int cores = 1;
  double niced = 0.0;   // core-seconds other processes with nice > 0 used (part of busy)
};

// The core-seconds of a period's niced CPU time (/proc/stat's nice column: user time of processes
// with nice > 0) that may yield to this run: none when the run is niced itself (its peers run at
// its level and do not yield), else all of it.
inline double yielding_niced_time(double niced_user_time, bool run_is_niced) {
  return run_is_niced ? 0.0 : std::max(niced_user_time, 0.0);
}

// The team size for the next period, given the one just used (`now`), the one the run began with
// (`full`), what the period measured, how many periods in a row a core was found idle and how
// many such periods it takes to go back.
inline int next_team_size(int now, int full, const CoreUse& use, int& idle_periods, int idle_periods_to_return = 2) {
  if (use.wall <= 0.0) return now;
  const double others = (use.busy - use.ours) / use.wall;              // cores other processes held
  const double idle = (use.cores * use.wall - use.busy) / use.wall;    // cores nobody used
  if (now > 1) {
    idle_periods = 0;
    return others > 0.5 ? 1 : now;
  }
  const double yielding = use.niced / use.wall;                       // cores niced processes held
  idle_periods = idle + yielding > 0.9 * (full - 1) ? idle_periods + 1 : 0;
  return idle_periods >= idle_periods_to_return ? full : now;
}

class ThreadGovernor {
 public:
  static constexpr double k_period_seconds = 0.5, k_first_period_seconds = 0.1;

  // `full`: the team size the run was given (1: nothing to govern).
  explicit ThreadGovernor(int full, std::string program)
      : full_(full), now_(full), program_(std::move(program)) {
    const char* fixed = std::getenv("DEM_FIXED_THREADS");
    enabled_ = full > 1 && !(fixed && std::string(fixed) == "1") && read(last_);
    cores_ = allowed_cores();
    errno = 0;
    niced_self_ = ::getpriority(PRIO_PROCESS, 0) > 0 && errno == 0;
  }

  // Between batches of steps: at the end of each period, maybe a new team size (applied here).
  void between_batches() {
    // A clock read; /proc/stat only once a period. The first period is short: a run that starts
    // on a busy machine must not spend half a second at the collapsed speed.
    const double period = periods_ == 0 ? k_first_period_seconds : k_period_seconds;
    if (!enabled_ || wall_now() - last_.wall < period) return;
    ++periods_;
    Sample s;
    if (!read(s)) return;
    const CoreUse use{s.wall - last_.wall, s.busy - last_.busy, s.ours - last_.ours, cores_,
                      yielding_niced_time(s.niced - last_.niced, niced_self_)};
    last_ = s;
    const int next = next_team_size(now_, full_, use, idle_periods_, idle_periods_to_return_);
    if (next == now_) return;
    // A return to the full team that the next period undoes (load that comes and goes) costs a
    // period at the collapsed speed: each one doubles the idle time asked for before the next.
    if (next < now_ && periods_ - returned_at_ <= 1 && returned_at_ > 0)
      idle_periods_to_return_ = std::min(2 * idle_periods_to_return_, 64);
    if (next > now_) returned_at_ = periods_;
    if (next < now_)
      std::fprintf(stderr, "\n%s: other processes hold %.1f of %d cores: running on 1 thread until a core is free\n",
                   program_.c_str(), (use.busy - use.ours) / use.wall, cores_);
    else
      std::fprintf(stderr, "\n%s: a core is free again: back to %d threads\n", program_.c_str(), next);
    now_ = next;
#ifdef _OPENMP
    omp_set_num_threads(now_);
#endif
  }

  int threads() const { return now_; }

 private:
  struct Sample {
    double wall = 0.0, busy = 0.0, ours = 0.0, niced = 0.0;
  };

  static double wall_now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  }

  // The busy time of the cores this process may run on (its affinity mask: a container's share
  // of a larger host counts, not the host), and this process's own CPU time.
  static bool read(Sample& s) {
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    if (::sched_getaffinity(0, sizeof allowed, &allowed) != 0) return false;
    std::ifstream stat("/proc/stat");
    std::string line;
    const double tick = 1.0 / static_cast<double>(::sysconf(_SC_CLK_TCK));
    double busy = 0.0, niced = 0.0;
    bool any = false;
    while (std::getline(stat, line)) {
      unsigned cpu = 0;
      double user, nice, system, idle, iowait, irq, softirq, steal;
      if (std::sscanf(line.c_str(), "cpu%u %lf %lf %lf %lf %lf %lf %lf %lf", &cpu, &user, &nice, &system, &idle, &iowait,
                      &irq, &softirq, &steal) != 9)
        continue;
      if (cpu >= CPU_SETSIZE || !CPU_ISSET(cpu, &allowed)) continue;
      busy += (user + nice + system + irq + softirq + steal) * tick;
      niced += nice * tick;
      any = true;
    }
    if (!any) return false;
    s.busy = busy;
    s.niced = niced;
    rusage r{};
    ::getrusage(RUSAGE_SELF, &r);
    s.ours = static_cast<double>(r.ru_utime.tv_sec + r.ru_stime.tv_sec) +
             1e-6 * static_cast<double>(r.ru_utime.tv_usec + r.ru_stime.tv_usec);
    s.wall = wall_now();
    return true;
  }

  static int allowed_cores() {
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    return ::sched_getaffinity(0, sizeof allowed, &allowed) == 0 ? CPU_COUNT(&allowed) : 1;
  }

  int full_, now_, cores_ = 1, idle_periods_ = 0, periods_ = 0, idle_periods_to_return_ = 2, returned_at_ = 0;
  bool enabled_ = false, niced_self_ = false;
  std::string program_;
  Sample last_;
};

}  // namespace dem
