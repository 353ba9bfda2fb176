// The chute driver end to end on small scenes: a run interrupted after a checkpoint and resumed
// ends bitwise equal (state and profiles) to one that was never interrupted; a run directory that
// holds a run is not overwritten; a resume may not change the physics; a bad state stops the run
// naming the particle and the step; a lifted-off verdict reaches metadata.json.
#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <fstream>
#include <sstream>

#include "kernel/state_hash.hpp"
#include "tests/support/scratch_directory.hpp"
#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_run.hpp"
#include "tools/chute/velocity_kick.hpp"

using namespace dem;
using dem::test::ScratchDirectory;

namespace {

// A 2D chute 20 d long with 150 disks, about 6 layers once they have landed (within 3 t_0): fixed
// 50000 steps, the last 20000 averaged in 10 blocks, checkpoints every 10000 steps.
ChuteConfig small_chute(const std::filesystem::path& dir, const std::vector<std::string>& more = {}) {
  std::vector<std::string> settings = {"scene.dimension=2",        "scene.length_x=20",     "scene.flowing=150",
                                       "scene.loose_packing_fraction=0.5", "run.tilt=24", "run.steps=50000",
                                       "run.average_steps=20000", "run.window_steps=10000", "output.checkpoint_every=10000",
                                       "output.directory=\"" + dir.string() + "\""};
  settings.insert(settings.end(), more.begin(), more.end());
  return parse_chute_config("", "test", settings);
}

std::string read_all(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

TEST_CASE("a run interrupted after a checkpoint and resumed ends bitwise equal to an uninterrupted one") {
  ScratchDirectory whole_dir("whole"), split_dir("split");
  const std::atomic<bool> no_stop{false};
  auto whole = ChuteRun<2>::start(small_chute(whole_dir.path()));
  const RunSummary whole_summary = whole->run(no_stop);
  CHECK(!whole_summary.interrupted);
  REQUIRE(std::filesystem::exists(whole_dir / "profiles.csv"));
  // Disks have no sigma_yy: unmeasured, null in metadata.json, where sigma_xz / sigma_zz is measured.
  CHECK(std::isnan(whole_summary.yy_ratio.mean));
  CHECK(std::isfinite(whole_summary.shear_ratio.mean));
  CHECK(read_all(whole_dir / "metadata.json").find("\"bulk_sigma_yy_over_sigma_zz\": null") != std::string::npos);

  // Interrupted inside the averaging window (it starts at step 30000), right after a checkpoint.
  auto first = ChuteRun<2>::start(small_chute(split_dir.path()));
  const RunSummary first_summary = first->run(no_stop, 40000);
  CHECK(first_summary.interrupted);
  CHECK(first_summary.steps == 40000);
  CHECK(!std::filesystem::exists(split_dir / "profiles.csv"));
  first.reset();
  auto resumed = ChuteRun<2>::resume(split_dir / "checkpoint.bin", {});
  CHECK(resumed->simulation().steps_done() == 40000);
  const RunSummary resumed_summary = resumed->run(no_stop);
  CHECK(!resumed_summary.interrupted);

  CHECK(state_hash(resumed->simulation().particles(), resumed->simulation().contacts()) ==
        state_hash(whole->simulation().particles(), whole->simulation().contacts()));
  CHECK(read_all(split_dir / "profiles.csv") == read_all(whole_dir / "profiles.csv"));
  CHECK(resumed_summary.bulk_phi.mean == whole_summary.bulk_phi.mean);
  CHECK(resumed_summary.flux == whole_summary.flux);
  // The time series was cut back to the checkpoint and continued: one row per sample, in order.
  std::ifstream series(split_dir / "timeseries.csv");
  std::string line;
  std::getline(series, line);
  CHECK(line.rfind("# chute time series", 0) == 0);  // the units
  std::getline(series, line);
  CHECK(line.rfind("step,time,", 0) == 0);
  std::uint64_t expected_step = 100, rows = 0, rows_with_contacts = 0;
  while (std::getline(series, line)) {
    CHECK(std::stoull(line.substr(0, line.find(','))) == expected_step);
    expected_step += 100;
    ++rows;
    // Column 7 is the contact count: the resumed stretch must be collisional, so history matters.
    std::istringstream fields(line);
    std::string field;
    for (int k = 0; k < 7; ++k) std::getline(fields, field, ',');
    if (rows > 300 && std::stoull(field) > 0) ++rows_with_contacts;
  }
  CHECK(rows == 500);
  CHECK(rows_with_contacts > 150);
}

TEST_CASE("a fresh run refuses a directory that holds a run, and keeps what is there") {
  ScratchDirectory dir("held");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=1000", "run.average_steps=0"}))->run(no_stop);
  const std::string before = read_all(dir / "checkpoint.bin");
  CHECK_THROWS_WITH_AS(ChuteRun<2>::start(small_chute(dir.path())), doctest::Contains("already holds a run"),
                       std::invalid_argument);
  CHECK(read_all(dir / "checkpoint.bin") == before);
}

TEST_CASE("a directory another run is writing is refused, fresh or resumed, and left as it is") {
  ScratchDirectory dir("locked");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=1000", "run.average_steps=0"}))->run(no_stop);
  const std::string before = read_all(dir / "metadata.json");
  {
    // The lock a live run holds (another open file description: flock excludes it in-process too).
    const RunDirectoryLock held(dir.path());
    CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(dir / "checkpoint.bin", {"run.steps=2000"}),
                         doctest::Contains("is in use by another chute run"), std::invalid_argument);
    ScratchDirectory fresh("locked-fresh");
    std::filesystem::create_directories(fresh.path());
    const RunDirectoryLock fresh_held(fresh.path());
    CHECK_THROWS_WITH_AS(ChuteRun<2>::start(small_chute(fresh.path(), {"run.steps=1000", "run.average_steps=0"})),
                         doctest::Contains("is in use by another chute run"), std::invalid_argument);
    CHECK(!std::filesystem::exists(fresh / "metadata.json"));
  }
  CHECK(read_all(dir / "metadata.json") == before);
  // Released (as a dead run's is), the directory is free again.
  CHECK(ChuteRun<2>::resume(dir / "checkpoint.bin", {"run.steps=2000"})->run(no_stop).steps == 2000);
}

TEST_CASE("a fresh run refuses a directory holding files of a run's names that are not a run's") {
  ScratchDirectory dir("users-files");
  std::filesystem::create_directories(dir.path());
  std::ofstream(dir / "config.toml") << "# my own notes\n[run]\ntilt = 22\n";
  std::ofstream(dir / "profiles.csv") << "z,phi\n";
  CHECK_THROWS_WITH_AS(ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=1000", "run.average_steps=0"})),
                       doctest::Contains("holds config.toml, profiles.csv but no chute run's metadata.json"),
                       std::invalid_argument);
  CHECK(read_all(dir / "config.toml") == "# my own notes\n[run]\ntilt = 22\n");
  CHECK(read_all(dir / "profiles.csv") == "z,phi\n");
}

TEST_CASE("a resume that leaves no steps, or cuts into its averaging window, is refused and changes nothing") {
  ScratchDirectory done_dir("finished"), mid_dir("averaging");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(done_dir.path(), {"run.steps=2000", "run.average_steps=0"}))->run(no_stop);
  const std::string metadata = read_all(done_dir / "metadata.json"), checkpoint = read_all(done_dir / "checkpoint.bin");
  for (const char* steps : {"run.steps=2000", "run.steps=1000"})
    CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(done_dir / "checkpoint.bin", {steps}),
                         doctest::Contains("is at step 2000 and finished; nothing to do"), std::invalid_argument);
  CHECK(read_all(done_dir / "metadata.json") == metadata);
  CHECK(read_all(done_dir / "checkpoint.bin") == checkpoint);
  // A --stop-after at or before the checkpoint's step is refused before the extension moves the
  // finished run's profiles aside.
  ScratchDirectory averaged_dir("finished-averaged");
  ChuteRun<2>::start(small_chute(averaged_dir.path(), {"run.steps=10000", "run.average_steps=5000"}))->run(no_stop);
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(averaged_dir / "checkpoint.bin", {"run.steps=15000"}, 10000),
                       doctest::Contains("--stop-after 10000 is not after the run's step 10000"), std::invalid_argument);
  CHECK(std::filesystem::exists(averaged_dir / "profiles.csv"));
  // A finished state whose finish never reached metadata.json (killed in between) is resumed as
  // it is: no steps, and the outputs of a finished run.
  std::ofstream(done_dir / "metadata.json") << "{\"status\": \"running\"}\n";
  CHECK(ChuteRun<2>::resume(done_dir / "checkpoint.bin", {})->run(no_stop).steps == 2000);
  CHECK(recorded_status(done_dir / "metadata.json") == "finished");
  // Stopped at step 40000 while averaging steps 30000-50000: shortening it would lose the window.
  ChuteRun<2>::start(small_chute(mid_dir.path()))->run(no_stop, 40000);
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(mid_dir / "checkpoint.bin", {"run.steps=45000"}),
                       doctest::Contains("averaging since step 30000; to average 20000 steps run.steps must be at least 50000"),
                       std::invalid_argument);
  // Shorter than the window itself: the fault named is run.steps, which a resume may change, not
  // run.average_steps, which it may not.
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(mid_dir / "checkpoint.bin", {"run.steps=15000"}),
                       doctest::Contains("to average 20000 steps run.steps must be at least 50000"), std::invalid_argument);
  // Stopped at 10000 before averaging and given run.steps = 10000 + average_steps: the window
  // begins at the checkpoint's step, whose sample was taken before it, and is averaged whole.
  ScratchDirectory early_dir("window-at-checkpoint");
  ChuteRun<2>::start(small_chute(early_dir.path()))->run(no_stop, 10000);
  const RunSummary early = ChuteRun<2>::resume(early_dir / "checkpoint.bin", {"run.steps=30000"})->run(no_stop);
  CHECK(early.averaged_from_step == 10000);
  REQUIRE(std::filesystem::exists(early_dir / "profiles.csv"));
  CHECK(std::isfinite(early.bulk_phi.mean));
  // ... bit for bit as a run of 30000 steps from the start (10000 is one of its checkpoints' steps).
  ScratchDirectory thirty_dir("thirty-steps");
  ChuteRun<2>::start(small_chute(thirty_dir.path(), {"run.steps=30000"}))->run(no_stop);
  CHECK(read_all(early_dir / "profiles.csv") == read_all(thirty_dir / "profiles.csv"));
  // Lengthened instead, it goes on, and its config.toml says what it goes on with.
  CHECK(ChuteRun<2>::resume(mid_dir / "checkpoint.bin", {"run.steps=60000"})->run(no_stop, 50000).steps == 50000);
  CHECK(read_all(mid_dir / "config.toml").find("steps = 60000") != std::string::npos);
}

// run.max_steps bounds the search for a steady state, not its average: a flow judged steady
// within average_steps of max_steps is averaged for its whole window, the same profiles, bit for
// bit, as a run given room for it (an averaging run resumed past max_steps too).
TEST_CASE("a steady-mode run judged steady just before run.max_steps averages its whole window") {
  ScratchDirectory roomy_dir("roomy"), tight_dir("tight"), resumed_dir("resumed");
  const std::atomic<bool> no_stop{false};
  const std::vector<std::string> steady = {"run.mode=\"steady\"", "run.tilt=22", "run.average_steps=20000",
                                           "run.window_steps=10000"};
  auto with = [&](std::vector<std::string> more) {
    more.insert(more.begin(), steady.begin(), steady.end());
    return more;
  };
  const RunSummary roomy = ChuteRun<2>::start(small_chute(roomy_dir.path(), with({"run.max_steps=600000"})))->run(no_stop);
  REQUIRE(roomy.steady_at_step > 0);
  const std::string max_steps = "run.max_steps=" + std::to_string(roomy.steady_at_step + 10000);
  const RunSummary tight = ChuteRun<2>::start(small_chute(tight_dir.path(), with({max_steps})))->run(no_stop);
  CHECK(tight.steady_at_step == roomy.steady_at_step);
  CHECK(tight.steps == roomy.steady_at_step + 20000);
  CHECK(read_all(tight_dir / "profiles.csv") == read_all(roomy_dir / "profiles.csv"));
  // Stopped at max_steps while averaging (at a scheduled checkpoint, so the same bits), a resume
  // goes on to the window's end.
  ChuteRun<2>::start(small_chute(resumed_dir.path(), with({max_steps})))->run(no_stop, roomy.steady_at_step + 10000);
  CHECK(ChuteRun<2>::resume(resumed_dir / "checkpoint.bin", {})->run(no_stop).steps == roomy.steady_at_step + 20000);
  CHECK(read_all(resumed_dir / "profiles.csv") == read_all(roomy_dir / "profiles.csv"));
  // A run that max_steps ended while averaging (its checkpoint says finished, its window open)
  // is resumed into its window, not refused as finished.
  ScratchDirectory cut_dir("cut");
  ChuteRun<2>::start(small_chute(cut_dir.path(), with({max_steps})))->run(no_stop, roomy.steady_at_step + 10000);
  CheckpointContents<2> cut = read_checkpoint<2>(cut_dir / "checkpoint.bin");
  REQUIRE(cut.driver_state.rfind("phase 1 ", 0) == 0);
  cut.driver_state.replace(0, 8, "phase 2 ");
  write_checkpoint(cut_dir / "checkpoint.bin", cut);
  std::ofstream(cut_dir / "metadata.json") << "{\"status\": \"finished\"}\n";
  CHECK(ChuteRun<2>::resume(cut_dir / "checkpoint.bin", {})->run(no_stop).steps == roomy.steady_at_step + 20000);
  CHECK(read_all(cut_dir / "profiles.csv") == read_all(roomy_dir / "profiles.csv"));
  // A finished steady run whose window is complete is still refused.
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(tight_dir / "checkpoint.bin", {"run.max_steps=900000"}),
                       doctest::Contains("finished in steady mode"), std::invalid_argument);
}

TEST_CASE("a run whose output cannot be written ends with an error and says failed, not running") {
  ScratchDirectory dir("unwritable");
  const std::atomic<bool> no_stop{false};
  auto run = ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=20000", "run.average_steps=0"}));
  // A directory where the first checkpoint goes: its rename over the target fails, as on a full disk.
  std::filesystem::create_directories(dir / "checkpoint.bin" / "in-the-way");
  CHECK_THROWS_WITH_AS(run->run(no_stop), doctest::Contains("(at step 10000); metadata.json says failed"),
                       std::runtime_error);
  CHECK(recorded_status(dir / "metadata.json") == "failed");
  // With a good checkpoint behind it the run is resumable, and says interrupted (what a scheduler
  // resumes): here the final profiles cannot be written.
  ScratchDirectory later("unwritable-later");
  auto second = ChuteRun<2>::start(small_chute(later.path(), {"run.steps=20000", "run.average_steps=10000"}));
  std::filesystem::create_directories(later / "profiles.csv" / "in-the-way");
  CHECK_THROWS_WITH_AS(second->run(no_stop), doctest::Contains("metadata.json says interrupted"), std::runtime_error);
  CHECK(recorded_status(later / "metadata.json") == "interrupted");
  CHECK(std::filesystem::is_regular_file(later / "checkpoint.bin"));
}

TEST_CASE("a resume may lengthen the run but not change its physics") {
  ScratchDirectory dir("resume-keys");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=5000", "run.average_steps=0"}))->run(no_stop);
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(dir / "checkpoint.bin", {"run.tilt=30"}),
                       doctest::Contains("'run.tilt' cannot change in a resumed run (stored: 24, --set: 30;"),
                       std::invalid_argument);
  // A changed fixed key is named as a change, not by the config check it would break first.
  for (const char* change : {"scene.dimension=3", "measure.blocks=7", "run.dt=1e-3", "contact.preset=\"lammps-chute-hooke\""})
    CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(dir / "checkpoint.bin", {change}),
                         doctest::Contains("cannot change in a resumed run (stored: "), std::invalid_argument);
  // The run's own tilt given again (a script passing its --set to the resume too) changes nothing.
  CHECK(ChuteRun<2>::resume(dir / "checkpoint.bin", {"run.steps=6000", "run.tilt=24.0", "scene.dimension=2"})->config().run.tilt_degrees == 24.0);
  // Where the pair table is rebuilt may change too: the contacts of every step are the same.
  auto longer = ChuteRun<2>::resume(dir / "checkpoint.bin",
                                    {"run.steps=6000", "run.flow_frame=true", "run.cell_order=\"columns\""});
  CHECK(longer->simulation().settings().neighbors.flow_frame);
  CHECK(longer->simulation().settings().neighbors.cell_order == CellOrder::columns);
  const RunSummary s = longer->run(no_stop);
  CHECK(s.steps == 6000);
}

TEST_CASE("an overlap above the guard stops the run naming the particles and the step") {
  ScratchDirectory dir("guard");
  const std::atomic<bool> no_stop{false};
  // A spring so soft that the weight of the pile alone (about 15 disks) presses 0.075 d deep.
  auto run = ChuteRun<2>::start(small_chute(dir.path(), {"contact.k_n=200", "contact.k_t=57", "run.average_steps=0"}));
  CHECK_THROWS_WITH_AS(run->run(no_stop), doctest::Contains("exceeds the guard's limit 0.05"), RunStateError);
}

TEST_CASE("a run started from another run's checkpoint takes over its particles and contacts at a new tilt") {
  ScratchDirectory first_dir("first"), second_dir("second");
  const std::atomic<bool> no_stop{false};
  auto first = ChuteRun<2>::start(small_chute(first_dir.path(), {"run.steps=30000", "run.average_steps=0"}));
  first->run(no_stop);
  const std::string checkpoint = (first_dir / "checkpoint.bin").string();
  auto second = ChuteRun<2>::start(small_chute(
      second_dir.path(), {"scene.start=\"checkpoint\"", "scene.checkpoint=\"" + checkpoint + "\"", "run.tilt=18"}));
  const auto &a = first->simulation(), &b = second->simulation();
  CHECK(b.steps_done() == 0);
  REQUIRE(b.particles().size() == a.particles().size());
  CHECK(b.contacts().touching_count() == a.contacts().touching_count());
  CHECK(b.settings().body_force.g_x == doctest::Approx(std::sin(18.0 * 3.141592653589793 / 180.0)));
  // The same particles at the same places with the same velocities (slots may differ: match by id).
  std::vector<double> z_of(a.particles().size()), vx_of(a.particles().size());
  for (std::size_t s = 0; s < a.particles().size(); ++s) {
    z_of[a.particles().id[s].value] = a.particles().pos_z[s];
    vx_of[a.particles().id[s].value] = a.particles().vel_x[s];
  }
  for (std::size_t s = 0; s < b.particles().size(); ++s) {
    CHECK(b.particles().pos_z[s] == z_of[b.particles().id[s].value]);
    CHECK(b.particles().vel_x[s] == vx_of[b.particles().id[s].value]);
  }
  const RunSummary summary = second->run(no_stop);
  CHECK(summary.steps == 50000);
}

// scene.stack = 3 from a flowing state: three copies of its mobile layer, each the one below
// shifted up by the layer's extent plus the gap and moving faster by the surface's speed, with
// the contacts inside each copy carried over and none between the copies. In 3D the lowest
// spheres sit in the rough base's hollows, below its top: the shift must span them too.
template <int Dim>
void check_stacked_start(const std::vector<std::string>& scene) {
  ScratchDirectory first_dir("first"), second_dir("second");
  const std::atomic<bool> no_stop{false};
  std::vector<std::string> first_settings = scene;
  first_settings.insert(first_settings.end(), {"run.steps=30000", "run.average_steps=0"});
  auto first = ChuteRun<Dim>::start(small_chute(first_dir.path(), first_settings));
  first->run(no_stop);
  const std::string checkpoint = (first_dir / "checkpoint.bin").string();
  const CheckpointContents<Dim> saved = read_checkpoint<Dim>(checkpoint);
  std::vector<std::string> second_settings = scene;
  second_settings.insert(second_settings.end(),
                         {"scene.start=\"checkpoint\"", "scene.checkpoint=\"" + checkpoint + "\"", "scene.stack=3"});
  const ChuteConfig second_config = small_chute(second_dir.path(), second_settings);
  auto second = ChuteRun<Dim>::start(second_config);
  const ParticleColumns<Dim>& a = saved.particles;
  const ParticleColumns<Dim>& b = second->simulation().particles();
  std::size_t mobile = 0;
  std::uint32_t max_id = 0;
  double bottom = 1e300, top = -1e300;
  std::vector<std::size_t> slot_of(a.size());
  for (std::size_t s = 0; s < a.size(); ++s) {
    max_id = std::max(max_id, a.id[s].value);
    slot_of[a.id[s].value] = s;
    if (a.frozen[s]) continue;
    ++mobile;
    bottom = std::min(bottom, a.pos_z[s] - a.radius[s]);
    top = std::max(top, a.pos_z[s] + a.radius[s]);
  }
  REQUIRE(b.size() == a.size() + 2 * mobile);
  const double rise = top - bottom + 0.5;
  // The surface speed: the mean x velocity of the highest 5 % of the mobile particles.
  std::vector<std::pair<double, double>> by_height;
  for (std::size_t s = 0; s < a.size(); ++s)
    if (!a.frozen[s]) by_height.push_back({a.pos_z[s], a.vel_x[s]});
  std::sort(by_height.begin(), by_height.end(), [](auto& x, auto& y) { return x.first > y.first; });
  const std::size_t highest = std::max<std::size_t>(1, static_cast<std::size_t>(0.05 * static_cast<double>(mobile)));
  double u_top = 0.0;
  for (std::size_t k = 0; k < highest; ++k) u_top += by_height[k].second;
  u_top /= static_cast<double>(highest);
  CHECK(u_top > 0.5);  // a flowing surface
  std::vector<double> lowest(3, 1e300), highest_top(3, -1e300);
  for (std::size_t s = 0; s < b.size(); ++s) {
    const std::uint32_t copy = b.id[s].value / (max_id + 1), original = b.id[s].value % (max_id + 1);
    REQUIRE(copy < 3);
    const std::size_t o = slot_of[original];
    CHECK(b.frozen[s] == a.frozen[o]);
    if (b.frozen[s]) {
      CHECK(copy == 0);
      continue;
    }
    CHECK(b.pos_x[s] == a.pos_x[o]);
    CHECK(b.pos_y[s] == a.pos_y[o]);
    CHECK(b.pos_z[s] == doctest::Approx(a.pos_z[o] + copy * rise).epsilon(1e-14));
    CHECK(b.vel_x[s] == doctest::Approx(a.vel_x[o] + copy * u_top).epsilon(1e-14));
    CHECK(b.vel_y[s] == a.vel_y[o]);
    CHECK(b.vel_z[s] == a.vel_z[o]);
    CHECK(b.omega_x[s] == a.omega_x[o]);
    CHECK(b.omega_y[s] == a.omega_y[o]);
    CHECK(b.omega_z[s] == a.omega_z[o]);
    lowest[copy] = std::min(lowest[copy], b.pos_z[s] - b.radius[s]);
    highest_top[copy] = std::max(highest_top[copy], b.pos_z[s] + b.radius[s]);
  }
  // Each copy's lowest point the gap above the highest point of the one below: no copy touches another.
  CHECK(lowest[1] - highest_top[0] == doctest::Approx(0.5).epsilon(1e-9));
  CHECK(lowest[2] - highest_top[1] == doctest::Approx(0.5).epsilon(1e-9));
  std::size_t inside = 0;  // contacts among mobile particles: each copy keeps its own
  for (const CarriedHistory& h : saved.resumed.history)
    if (!a.frozen[slot_of[h.first.value]] && !a.frozen[slot_of[h.second.value]]) ++inside;
  CHECK(inside > 0);
  CHECK(second->simulation().contacts().touching_count() == saved.resumed.history.size() + 2 * inside);
  const RunSummary summary = second->run(no_stop);
  CHECK(summary.steps == second_config.run.steps);
}

TEST_CASE("a stacked start: copies of a flowing layer one above the other, each carrying its contacts") {
  SUBCASE("2D") { check_stacked_start<2>({}); }
  SUBCASE("3D, its lowest spheres in the base's hollows") {
    check_stacked_start<3>({"scene.dimension=3", "scene.length_x=5", "scene.length_y=5", "scene.flowing=200",
                            "scene.loose_packing_fraction=0.3"});
  }
}

// scene.perturb from a flowing state: every mobile velocity kicked by about the rms asked for,
// the momentum kept, the positions and the base untouched; a seed repeats its kicks. And the
// physics a replica rests on: the flow is chaotic, so two runs kicked by 1e-6 with different
// seeds grow far apart in a few t_0, while two unkicked restarts stay identical.
template <int Dim>
void check_perturbed_start(const std::vector<std::string>& scene) {
  ScratchDirectory source_dir("source");
  const std::atomic<bool> no_stop{false};
  std::vector<std::string> source_settings = scene;
  source_settings.insert(source_settings.end(), {"run.steps=30000", "run.average_steps=0"});
  ChuteRun<Dim>::start(small_chute(source_dir.path(), source_settings))->run(no_stop);
  const std::string checkpoint = (source_dir / "checkpoint.bin").string();
  const CheckpointContents<Dim> saved = read_checkpoint<Dim>(checkpoint);
  const ParticleColumns<Dim>& a = saved.particles;
  ScratchDirectory kicked_dir("kicked"), again_dir("again"), one_dir("one"), other_dir("other"), plain_dir("plain"),
      plain2_dir("plain2");
  auto restart = [&](const ScratchDirectory& dir, const std::string& perturb, const std::string& seed) {
    std::vector<std::string> settings = scene;
    settings.insert(settings.end(), {"scene.start=\"checkpoint\"", "scene.checkpoint=\"" + checkpoint + "\"",
                                     "scene.perturb=" + perturb, "scene.seed=" + seed, "run.steps=20000",
                                     "run.average_steps=0"});
    return ChuteRun<Dim>::start(small_chute(dir.path(), settings));
  };
  std::vector<std::size_t> slot_of(a.size());
  for (std::size_t s = 0; s < a.size(); ++s) slot_of[a.id[s].value] = s;
  // The kicks of one start, by id: (velocity now - the checkpoint's) per axis.
  auto kicks = [&](const ParticleColumns<Dim>& b) {
    std::vector<Vec3> k(b.size());
    for (std::size_t s = 0; s < b.size(); ++s) {
      const std::size_t o = slot_of[b.id[s].value];
      CHECK(b.pos_x[s] == a.pos_x[o]);
      CHECK(b.pos_z[s] == a.pos_z[o]);
      k[b.id[s].value] = {b.vel_x[s] - a.vel_x[o], b.vel_y[s] - a.vel_y[o], b.vel_z[s] - a.vel_z[o]};
      if (b.frozen[s]) CHECK((k[b.id[s].value].x == 0.0 && k[b.id[s].value].z == 0.0));
    }
    return k;
  };
  auto kicked = restart(kicked_dir, "1e-3", "2");
  const ParticleColumns<Dim>& b = kicked->simulation().particles();
  const std::vector<Vec3> k2 = kicks(b);
  double sum_x = 0.0, sum_y = 0.0, sum_z = 0.0, sq_x = 0.0, sq_z = 0.0, sq_y = 0.0, mobile = 0.0;
  for (std::size_t s = 0; s < b.size(); ++s) {
    if (b.frozen[s]) continue;
    const Vec3 k = k2[b.id[s].value];
    sum_x += b.mass[s] * k.x, sum_y += b.mass[s] * k.y, sum_z += b.mass[s] * k.z;
    sq_x += k.x * k.x, sq_z += k.z * k.z, sq_y += k.y * k.y, mobile += 1.0;
  }
  // The momentum kept: unremoved, the kicks' sum would be about M rms / sqrt(N), 1e-2 here; what
  // is left is the rounding of velocities of order 1.
  CHECK(std::abs(sum_x) < 1e-12);
  CHECK(std::abs(sum_y) < 1e-12);
  CHECK(std::abs(sum_z) < 1e-12);
  // rms 1e-3 per axis; 150-200 samples give it to about 6 %.
  CHECK(std::sqrt(sq_x / mobile) / 1e-3 == doctest::Approx(1.0).epsilon(0.2));
  CHECK(std::sqrt(sq_z / mobile) / 1e-3 == doctest::Approx(1.0).epsilon(0.2));
  if constexpr (Dim == 2) CHECK(sq_y == 0.0);
  if constexpr (Dim == 3) CHECK(std::sqrt(sq_y / mobile) / 1e-3 == doctest::Approx(1.0).epsilon(0.2));
  auto again = restart(again_dir, "1e-3", "2");
  const std::vector<Vec3> k2_again = kicks(again->simulation().particles());
  for (std::size_t i = 0; i < k2.size(); ++i)
    CHECK((k2[i].x == k2_again[i].x && k2[i].y == k2_again[i].y && k2[i].z == k2_again[i].z));
  // Divergence: two tiny kicks with different seeds, against the unkicked restart.
  auto one = restart(one_dir, "1e-6", "3");
  auto other = restart(other_dir, "1e-6", "4");
  auto plain = restart(plain_dir, "0", "3");
  auto plain2 = restart(plain2_dir, "0", "4");
  for (auto* r : {one.get(), other.get(), plain.get(), plain2.get()}) r->run(no_stop);
  auto rms_difference = [](const ParticleColumns<Dim>& p, const ParticleColumns<Dim>& q) {
    std::vector<double> vx(p.size());
    for (std::size_t s = 0; s < p.size(); ++s) vx[p.id[s].value] = p.vel_x[s];
    double sq = 0.0;
    for (std::size_t s = 0; s < q.size(); ++s) sq += (q.vel_x[s] - vx[q.id[s].value]) * (q.vel_x[s] - vx[q.id[s].value]);
    return std::sqrt(sq / static_cast<double>(q.size()));
  };
  CHECK(rms_difference(plain->simulation().particles(), plain2->simulation().particles()) == 0.0);  // seed unused
  // 0.29-0.31 in 2 t_0 from kicks of 1e-6: the flow amplifies them by some 1e5.
  CHECK(rms_difference(one->simulation().particles(), other->simulation().particles()) > 1e-3);
}

// The kick itself on 3000 spheres of unequal masses: Gaussian per axis (68.3 % of the deviates
// within one rms, 95.4 % within two: the normal distribution's own fractions), the momentum of
// the kicks zero however the masses differ, the same kicks by id whatever the slot order, the
// frozen particles untouched.
TEST_CASE("a velocity kick is Gaussian, keeps the momentum and follows the ids, not the slots") {
  constexpr std::size_t n = 3000;
  ParticleColumns<3> p, shuffled;
  std::vector<std::size_t> order(n);
  for (std::size_t k = 0; k < n; ++k) order[k] = (k * 1237) % n;  // 1237 is prime to 3000: a permutation
  for (std::size_t k = 0; k < n; ++k) {
    p.add(ParticleId{static_cast<std::uint32_t>(k)}, 0.0, 0.0, double(k), 1.0, 1.0 + double(k % 7) / 3.0);
    const std::size_t q = order[k];
    shuffled.add(ParticleId{static_cast<std::uint32_t>(q)}, 0.0, 0.0, double(q), 1.0, 1.0 + double(q % 7) / 3.0);
  }
  for (std::size_t k = 0; k < n; k += 100) p.freeze(static_cast<ParticleIndex>(k));
  for (std::size_t k = 0; k < n; ++k)
    if (order[k] % 100 == 0) shuffled.freeze(static_cast<ParticleIndex>(k));
  const double rms = 0.01;
  kick_velocities(p, rms, 5);
  kick_velocities(shuffled, rms, 5);
  double momentum[3] = {0.0, 0.0, 0.0}, within1 = 0.0, within2 = 0.0, count = 0.0, sq = 0.0;
  for (std::size_t s = 0; s < n; ++s) {
    if (p.frozen[s]) {
      CHECK((p.vel_x[s] == 0.0 && p.vel_y[s] == 0.0 && p.vel_z[s] == 0.0));
      continue;
    }
    const double v[3] = {p.vel_x[s], p.vel_y[s], p.vel_z[s]};
    for (int a = 0; a < 3; ++a) {
      momentum[a] += p.mass[s] * v[a];
      within1 += std::abs(v[a]) < rms;
      within2 += std::abs(v[a]) < 2.0 * rms;
      sq += v[a] * v[a];
      count += 1.0;
    }
  }
  for (double m : momentum) CHECK(std::abs(m) < 1e-13);
  CHECK(std::sqrt(sq / count) / rms == doctest::Approx(1.0).epsilon(0.03));  // 8900 deviates: 0.8 % scatter
  CHECK(within1 / count == doctest::Approx(0.6827).epsilon(0.03));
  CHECK(within2 / count == doctest::Approx(0.9545).epsilon(0.01));
  for (std::size_t k = 0; k < n; ++k) {  // slot k of `shuffled` holds id order[k], slot order[k] of p
    const std::size_t s = order[k];
    CHECK((shuffled.vel_x[k] == p.vel_x[s] && shuffled.vel_y[k] == p.vel_y[s] && shuffled.vel_z[k] == p.vel_z[s]));
  }
}

TEST_CASE("a perturbed start: a replica of a flowing state, kicked by a seed's noise, parts from its source") {
  SUBCASE("2D") { check_perturbed_start<2>({}); }
  SUBCASE("3D") {
    check_perturbed_start<3>({"scene.dimension=3", "scene.length_x=5", "scene.length_y=5", "scene.flowing=200",
                              "scene.loose_packing_fraction=0.3"});
  }
}

namespace {

std::vector<std::string> series_rows(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::vector<std::string> rows;
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '#' && line.rfind("step,", 0) != 0) rows.push_back(line);
  return rows;
}

std::uint64_t row_step(const std::string& row) { return std::stoull(row.substr(0, row.find(','))); }

}  // namespace

TEST_CASE("a run that ends before any averaging reports its averages as unmeasured, not as 0") {
  ScratchDirectory dir("unmeasured");
  const std::atomic<bool> no_stop{false};
  const RunSummary s =
      ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=1000", "run.average_steps=0"}))->run(no_stop);
  CHECK(std::isnan(s.bulk_phi.mean));
  CHECK(std::isnan(s.flux));
  CHECK(!std::filesystem::exists(dir / "profiles.csv"));  // no averager: nothing to write
  const std::string meta = read_all(dir / "metadata.json");
  CHECK(meta.find("\"bulk_packing_fraction\": null") != std::string::npos);
  CHECK(meta.find("\"averaged_from_step\": null") != std::string::npos);
  CHECK(meta.find("\"steady_at_step\": null") != std::string::npos);
  CHECK(meta.find("\"mass_flux\": null") != std::string::npos);
  CHECK(meta.find("\"kinetic_per_particle\": \"m g d") != std::string::npos);  // the units table
}

TEST_CASE("the summary line gives the mass flux in the unit metadata.json names, per unit width in 3D only") {
  RunSummary s;
  s.bulk_phi = {0.6, 0.001, 10};
  s.flux = 12.5;
  s.flux_error = 0.5;
  for (int dimension : {2, 3}) {
    const std::string unit = run_output_units(dimension)["summary"]["mass_flux"];
    CHECK(summary_line(s, dimension, 1).find("mass flux 12.500 +- 0.500 " + unit + ",") != std::string::npos);
  }
  CHECK(summary_line(s, 2, 1).find("width") == std::string::npos);
  CHECK(summary_line(s, 3, 1).find("(1 thread)") != std::string::npos);
  CHECK(summary_line(s, 3, 2).find("(2 threads)") != std::string::npos);
}

TEST_CASE("a lifted-off verdict reaches metadata.json by its name, with the window that decided it") {
  ScratchDirectory dir("lifted-off");
  std::filesystem::create_directories(dir.path());
  RunSummary s;
  s.flow = FlowState::lifted_off;
  s.steps = 4000000;
  const std::string window = "lifted_off (window 8: KE/N 250 +- 3, flux 900 +- 5, phi next to the base 0.5 against the bulk's 0.56)";
  s.verdict = flow_verdict({s.flow, false, 0, s.steps, false, window});
  CHECK(s.verdict.find("lifted off the base") != std::string::npos);
  CHECK(s.verdict.find(window) != std::string::npos);
  write_run_metadata(dir / "metadata.json", {"finished", 3, 28.0, 100, 1, 0, "test", ""}, s);
  const std::string meta = read_all(dir / "metadata.json");
  CHECK(meta.find("\"flow_state\": \"lifted_off\"") != std::string::npos);
  CHECK(meta.find("phi next to the base 0.5") != std::string::npos);
}

TEST_CASE("a finished run extended by run.steps averages the new window, bitwise as a run of that length") {
  ScratchDirectory whole_dir("whole-length"), short_dir("extended");
  const std::atomic<bool> no_stop{false};
  // The whole run averages steps 10000-15000; the short one 5000-10000, then is extended to 15000.
  auto whole = ChuteRun<2>::start(small_chute(whole_dir.path(), {"run.steps=15000", "run.average_steps=5000"}));
  const RunSummary whole_summary = whole->run(no_stop);
  ChuteRun<2>::start(small_chute(short_dir.path(), {"run.steps=10000", "run.average_steps=5000"}))->run(no_stop);
  const std::string first_profiles = read_all(short_dir / "profiles.csv");
  REQUIRE(!first_profiles.empty());

  // Too short to hold a whole averaging window after step 10000: refused, naming the minimum.
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(short_dir / "checkpoint.bin", {"run.steps=12000"}),
                       doctest::Contains("run.steps must be at least 15000"), std::invalid_argument);
  auto extended = ChuteRun<2>::resume(short_dir / "checkpoint.bin", {"run.steps=15000"});
  const RunSummary s = extended->run(no_stop);
  CHECK(s.steps == 15000);
  CHECK(s.averaged_from_step == 10000);
  REQUIRE(!std::isnan(s.bulk_phi.mean));
  CHECK(s.bulk_phi.mean == whole_summary.bulk_phi.mean);
  CHECK(s.flux == whole_summary.flux);
  CHECK(read_all(short_dir / "profiles.csv") == read_all(whole_dir / "profiles.csv"));
  CHECK(read_all(short_dir / "profiles_to_step_10000.csv") == first_profiles);  // the first window's, kept
}

TEST_CASE("a run resumed into another directory takes its time series along; damaged rows are dropped") {
  ScratchDirectory first_dir("series-from"), second_dir("series-to");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(first_dir.path(), {"run.steps=5000", "run.average_steps=0",
                                                    "output.checkpoint_every=1000"}))
      ->run(no_stop, 3000);
  // Damage: a garbage row among the kept ones and a row cut short by a crash after the checkpoint.
  {
    std::ofstream series(first_dir / "timeseries.csv", std::ios::app);
    series << "garbage\n3100,0.31,1.5\n";
  }
  const std::string before = read_all(first_dir / "timeseries.csv");
  auto resumed = ChuteRun<2>::resume(first_dir / "checkpoint.bin",
                                     {"output.directory=\"" + second_dir.path().string() + "\""});
  const RunSummary s = resumed->run(no_stop);
  CHECK(s.steps == 5000);
  CHECK(read_all(first_dir / "timeseries.csv") == before);  // the source is left as it was
  const std::vector<std::string> rows = series_rows(second_dir / "timeseries.csv");
  REQUIRE(rows.size() == 50);
  for (std::size_t k = 0; k < rows.size(); ++k) CHECK(row_step(rows[k]) == 100 * (k + 1));
  CHECK(std::filesystem::exists(second_dir / "config.toml"));
  CHECK(std::filesystem::exists(second_dir / "checkpoint.bin"));
}

TEST_CASE("a time series from before the per-particle energy column is continued in today's columns") {
  ScratchDirectory dir("old-series");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=3000", "run.average_steps=0", "output.checkpoint_every=1000"}))
      ->run(no_stop, 2000);
  // Rewrite the file in the older layout: no preamble, no kinetic_per_particle column.
  std::ostringstream old;
  old << "step,time,kinetic_translational,kinetic_rotational,mass_flux,contacts,max_overlap,steps_per_second\n";
  for (const std::string& row : series_rows(dir / "timeseries.csv")) {
    std::string fields = row;
    const std::size_t fourth = [&] {
      std::size_t at = 0;
      for (int k = 0; k < 4; ++k) at = fields.find(',', at) + 1;
      return at;
    }();
    const std::size_t fifth = fields.find(',', fourth) + 1;
    old << fields.erase(fourth, fifth - fourth) << '\n';
  }
  const std::vector<std::string> today = series_rows(dir / "timeseries.csv");
  {
    std::ofstream(dir / "timeseries.csv") << old.str();
  }
  ChuteRun<2>::resume(dir / "checkpoint.bin", {})->run(no_stop);
  const std::vector<std::string> rows = series_rows(dir / "timeseries.csv");
  REQUIRE(rows.size() == 30);
  for (std::size_t k = 0; k < today.size(); ++k) CHECK(rows[k] == today[k]);  // the column derived again, exactly
}

TEST_CASE("a run directory left without a checkpoint is started afresh") {
  ScratchDirectory dir("no-checkpoint");
  std::filesystem::create_directories(dir.path());
  std::ofstream(dir / "metadata.json") << "{\"status\": \"running\"}\n";
  std::ofstream(dir / "timeseries.csv") << "step,time\n";
  const std::atomic<bool> no_stop{false};
  const RunSummary s =
      ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=1000", "run.average_steps=0"}))->run(no_stop);
  CHECK(s.steps == 1000);
  CHECK(series_rows(dir / "timeseries.csv").size() == 10);
  CHECK(read_all(dir / "metadata.json").find("\"status\": \"finished\"") != std::string::npos);
}

TEST_CASE("a starting state that no chute can hold is refused: through the base, absurd speed, overlap, dimension") {
  ScratchDirectory dir("bad-start");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=2000", "run.average_steps=0"}))->run(no_stop);
  const CheckpointContents<2> good = read_checkpoint<2>(dir / "checkpoint.bin");
  std::size_t mobile = 0;
  while (good.particles.frozen[mobile]) ++mobile;
  auto forged = [&](const std::string& name, auto&& change) {
    CheckpointContents<2> c = good;
    change(c);
    const std::filesystem::path file = dir / name / "checkpoint.bin";
    std::filesystem::create_directories(file.parent_path());
    write_checkpoint(file, c);
    return file;
  };
  const auto below = forged("below", [&](auto& c) { c.particles.pos_z[mobile] = -400000.0; });
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(below, {}), doctest::Contains("is below the base"), RunStateError);
  const auto fast = forged("fast", [&](auto& c) { c.particles.vel_x[mobile] = 1e10; });
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(fast, {}), doctest::Contains("above 1000 (0.1 d per step)"), RunStateError);
  const auto high = forged("high", [&](auto& c) { c.particles.pos_z[mobile] = 1e300; });
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(high, {}), doctest::Contains("above any height"), RunStateError);
  const auto overlapping = forged("overlap", [&](auto& c) {
    std::size_t other = mobile + 1;
    while (c.particles.frozen[other]) ++other;
    c.particles.pos_x[other] = c.particles.pos_x[mobile] + 0.3;
    c.particles.pos_z[other] = c.particles.pos_z[mobile];
  });
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(overlapping, {}), doctest::Contains("the starting state has an overlap"),
                       RunStateError);
  const auto three_d = forged("dimension", [&](auto& c) { c.config_toml = to_toml(parse_chute_config("", "3D")); });
  CHECK_THROWS_WITH_AS(ChuteRun<2>::resume(three_d, {}), doctest::Contains("its stored config says scene.dimension = 3"),
                       CheckpointError);
}

TEST_CASE("a particle that tunnels through the base during the run stops it naming the particle") {
  ScratchDirectory dir("tunnel");
  const std::atomic<bool> no_stop{false};
  ChuteRun<2>::start(small_chute(dir.path(), {"run.steps=2000", "run.average_steps=0"}))->run(no_stop);
  CheckpointContents<2> c = read_checkpoint<2>(dir / "checkpoint.bin");
  std::size_t mobile = 0;
  while (c.particles.frozen[mobile]) ++mobile;
  c.particles.vel_z[mobile] = -900.0;  // below the speed limit: 0.09 d per step, through the base in 100 steps
  const std::filesystem::path file = dir / "fall" / "checkpoint.bin";
  std::filesystem::create_directories(file.parent_path());
  write_checkpoint(file, c);
  auto run = ChuteRun<2>::resume(file, {"run.steps=10000"});
  CHECK_THROWS_WITH_AS(run->run(no_stop), doctest::Contains("is below the base"), RunStateError);
}
