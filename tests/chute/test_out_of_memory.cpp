// A run that runs out of memory after its setup (std::bad_alloc in the run loop) ends as failed:
// metadata.json says so instead of "running", the error says what happened and at which step, and
// the last good checkpoint is kept. The machine's memory cannot be exhausted on purpose in a test,
// so this binary replaces the global operator new with one that refuses, once armed, every
// request of a given size or more made outside a parallel region: the small scene's state (its
// checkpoint, a few tens of kB) is then the first thing the run loop cannot allocate, while the
// metadata (a few kB) still fits. (An exception cannot leave an OpenMP region: a bad_alloc inside
// the force stage ends the program, and no driver can write anything then.) And the memory check:
// a cgroup's limit counts its page cache as free.
#include <doctest/doctest.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <new>
#include <sstream>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "io/memory_budget.hpp"
#include "tests/support/scratch_directory.hpp"
#include "tools/chute/chute_run.hpp"

namespace {

std::atomic<std::size_t> g_refuse_from_bytes{std::numeric_limits<std::size_t>::max()};

bool in_parallel_region() {
#ifdef _OPENMP
  return omp_get_level() > 0;  // inactive regions (one thread) too
#else
  return false;
#endif
}

void* allocate(std::size_t bytes) {
  if (bytes >= g_refuse_from_bytes.load(std::memory_order_relaxed) && !in_parallel_region()) throw std::bad_alloc();
  if (void* p = std::malloc(bytes == 0 ? 1 : bytes)) return p;
  throw std::bad_alloc();
}

}  // namespace

void* operator new(std::size_t bytes) { return allocate(bytes); }
void* operator new[](std::size_t bytes) { return allocate(bytes); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace dem;
using dem::test::ScratchDirectory;

namespace {

std::string read_all(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Refuses large allocations for its scope.
struct RefuseAllocations {
  explicit RefuseAllocations(std::size_t from_bytes) { g_refuse_from_bytes = from_bytes; }
  ~RefuseAllocations() { g_refuse_from_bytes = std::numeric_limits<std::size_t>::max(); }
};

}  // namespace

TEST_CASE("running out of memory in the run loop ends the run as failed, with the step and a clear message") {
  ScratchDirectory dir("out-of-memory");
  const std::atomic<bool> no_stop{false};
  // The 2D chute of test_chute_run.cpp (150 disks on a row base), 2000 steps, a checkpoint at 1000.
  const ChuteConfig config = parse_chute_config(
      "", "test",
      {"scene.dimension=2", "scene.length_x=20", "scene.flowing=150", "scene.loose_packing_fraction=0.5",
       "run.steps=2000", "run.average_steps=0", "run.window_steps=1000", "output.checkpoint_every=1000",
       "output.directory=\"" + dir.path().string() + "\""});
  auto run = ChuteRun<2>::start(config);
  std::string message;
  {
    const RefuseAllocations refuse(16 * 1024);
    try {
      run->run(no_stop);
    } catch (const RunOutOfMemory& e) {
      message = e.what();
    }
  }
  MESSAGE(message);
  CHECK(message.find("out of memory at step 1000") != std::string::npos);
  CHECK(message.find("no checkpoint was written before it") != std::string::npos);
  const std::string meta = read_all(dir / "metadata.json");
  CHECK(meta.find("\"status\": \"failed\"") != std::string::npos);
  CHECK(meta.find("\"status\": \"running\"") == std::string::npos);
  CHECK(recorded_status(dir / "metadata.json") == "failed");
}

TEST_CASE("a cgroup's limit leaves what is not taken, the page cache counted as free") {
  dem::test::ScratchDirectory dir("cgroup");
  std::filesystem::create_directories(dir.path());
  auto write = [&](const char* name, const std::string& text) { std::ofstream(dir / name) << text; };
  // 4 GB allowed, 3.5 GB charged of which 3 GB is page cache: 3.5 GB is left, not 0.5 GB.
  write("memory.max", "4000000000\n");
  write("memory.current", "3500000000\n");
  write("memory.stat", "anon 400000000\nfile 3000000000\nkernel 100000000\n");
  CHECK(dem::cgroup_headroom(dir.path().string()) == doctest::Approx(3.5e9));
  write("memory.stat", "anon 3400000000\nfile 0\n");
  CHECK(dem::cgroup_headroom(dir.path().string()) == doctest::Approx(0.5e9));
  write("memory.max", "max\n");
  CHECK(dem::cgroup_headroom(dir.path().string()) == 0.0);  // no limit
}
