// The checkpoint format's must-shows: a write-read round trip loses nothing and a run resumed from
// the file continues bit for bit; a writer killed by SIGKILL mid-write leaves the previous
// checkpoint readable; cut, damaged, foreign, newer and wrong-dimension files are refused with the
// file and the problem named; a failed write leaves the old file byte-identical.
#include <doctest/doctest.h>

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "kernel/state_hash.hpp"
#include "scenes/packings.hpp"
#include "tests/support/scratch_directory.hpp"
#include "tools/chute/checkpoint.hpp"

using namespace dem;
using dem::test::ScratchDirectory;
namespace fs = std::filesystem;

namespace {


std::string file_bytes(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void put_file_bytes(const fs::path& file, const std::string& bytes) {
  std::ofstream(file, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// A dense frictional packing on a frozen bottom layer under chute gravity, reordered at every
// build, so that a resume must carry history, forces, image counters, the slot order and, for
// Gear, the derivative columns.
template <int Dim>
Simulation<Dim> dense_packing(Integrator integrator = Integrator::velocity_verlet) {
  SimulationSettings s;
  s.integrator = integrator;
  s.contact = contact_preset("3d-hertz");
  s.body_force = BodyForce::chute(24.0);
  s.dt = 1e-4;
  s.neighbors.skin = 0.1;
  s.neighbors.reorder_every = 1;
  return Simulation<Dim>(scenes::jittered_lattice<Dim>(8, 6, 8, 0.97, 0.05, true, 7), PeriodicBox(8 * 0.97, 6 * 0.97),
                         s);
}

template <class Columns>
std::vector<std::string> column_bytes(const Columns& p) {
  std::vector<std::string> columns;
  p.for_each_column([&](const auto& values) {
    columns.emplace_back(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(values[0]));
  });
  return columns;
}

std::string history_bytes(const std::vector<CarriedHistory>& history) {
  std::string bytes;
  for (const CarriedHistory& h : history) {
    const double shear[3] = {h.shear.x, h.shear.y, h.shear.z};
    bytes.append(reinterpret_cast<const char*>(&h.first.value), 4);
    bytes.append(reinterpret_cast<const char*>(&h.second.value), 4);
    bytes.append(reinterpret_cast<const char*>(shear), sizeof shear);
  }
  return bytes;
}

// The documented layout (docs/checkpoint.md), for forging files that pass the checksum.
constexpr std::size_t k_header_bytes = 40;

std::size_t section_body(const std::string& bytes, std::string_view tag) {
  std::size_t at = k_header_bytes;
  while (bytes.compare(at, 4, tag) != 0) {
    std::uint64_t length;
    std::memcpy(&length, bytes.data() + at + 4, 8);
    at += 12 + length;
  }
  return at + 12;
}

void reseal(std::string& bytes) {
  const std::uint64_t payload = bytes.size() - k_header_bytes;
  std::memcpy(bytes.data() + 28, &payload, 8);
  const std::uint32_t crc = crc32(std::string_view(bytes).substr(k_header_bytes),
                                  crc32(std::string_view(bytes).substr(0, 36)));
  std::memcpy(bytes.data() + 36, &crc, 4);
}

std::string refusal(const fs::path& file, const std::string& problem) {
  return "checkpoint " + file.string() + ": " + problem;
}

}  // namespace

TEST_CASE("crc32 is the standard CRC-32 (zlib, PNG) and chains") {
  CHECK(crc32("123456789") == 0xCBF43926u);
  CHECK(crc32("56789", crc32("1234")) == 0xCBF43926u);
  CHECK(crc32("") == 0u);
}

TEST_CASE_TEMPLATE("a checkpoint round trip loses nothing, and a run resumed from it continues bit for bit", T,
                   std::integral_constant<int, 2>, std::integral_constant<int, 3>) {
  constexpr int dim = T::value;
  ScratchDirectory dir("round-trip");
  const fs::path file = dir / "chute.ckpt";
  for (const Integrator integrator : {Integrator::velocity_verlet, Integrator::gear3}) {
    const bool gear = integrator == Integrator::gear3;
    CAPTURE(gear);
    Simulation<dim> original = dense_packing<dim>(integrator);
    original.run(150);
    std::mt19937_64 rng(42);
    rng.discard(10);
    std::ostringstream rng_text;
    rng_text << rng;
    const std::string driver_blob("averages\0\x01\xff detector", 20);  // binary, with a zero byte
    const CheckpointContents<dim> saved =
        capture_checkpoint(original, "[run]\nsteps = 400\n", driver_blob, rng_text.str());
    REQUIRE(!saved.resumed.history.empty());
    REQUIRE(saved.resumed.gear.empty() == !gear);
    write_checkpoint(file, saved);

    CHECK(checkpoint_dimension(file) == dim);
    const CheckpointContents<dim> loaded = read_checkpoint<dim>(file);
    CHECK(loaded.config_toml == saved.config_toml);
    CHECK(loaded.driver_state == driver_blob);
    CHECK((loaded.rng_state == saved.rng_state));
    CHECK(std::memcmp(&loaded.box, &saved.box, sizeof(PeriodicBox)) == 0);
    CHECK(column_bytes(loaded.particles) == column_bytes(saved.particles));
    CHECK(column_bytes(loaded.resumed.gear) == column_bytes(saved.resumed.gear));
    CHECK(history_bytes(loaded.resumed.history) == history_bytes(saved.resumed.history));
    CHECK(loaded.resumed.step == 150);
    CHECK(loaded.resumed.builds == saved.resumed.builds);

    std::mt19937_64 restored_rng;
    std::istringstream(loaded.rng_state) >> restored_rng;
    CHECK(restored_rng() == rng());

    Simulation<dim> resumed(loaded.particles, loaded.box, original.settings(), loaded.resumed);
    original.run(250);
    resumed.run(250);
    CHECK(resumed.steps_done() == original.steps_done());
    CHECK(resumed.neighbors().builds() == original.neighbors().builds());
    const std::uint64_t expected = state_hash(original.particles(), original.contacts());
    CHECK(state_hash(resumed.particles(), resumed.contacts()) == expected);

    // The comparison can fail: without the stored forces of the saved step (velocity Verlet's
    // first half-kick) or the derivative columns (Gear's prediction) the run takes other steps.
    CheckpointContents<dim> incomplete = loaded;
    if (gear)
      incomplete.resumed.gear = GearColumns{};
    else
      std::fill(incomplete.particles.force_z.begin(), incomplete.particles.force_z.end(), 0.0);
    Simulation<dim> wrong(incomplete.particles, incomplete.box, original.settings(), incomplete.resumed);
    wrong.run(250);
    CHECK(state_hash(wrong.particles(), wrong.contacts()) != expected);
  }
}

TEST_CASE("a checkpoint write killed by SIGKILL leaves the previous checkpoint readable") {
  ScratchDirectory dir("sigkill");
  const fs::path file = dir / "chute.ckpt";
  Simulation<3> sim = dense_packing<3>();
  CheckpointContents<3> contents = capture_checkpoint(sim, "[run]\nsteps = 1\n", "", "");
  // 4 MB per write (about 15 ms with the fsync), so that a kill can land inside one.
  const auto blob_of_version = [](std::uint64_t version) {
    std::string blob(std::size_t{4} << 20, '\0');
    for (std::size_t k = 0; k < blob.size(); k += 8) std::memcpy(blob.data() + k, &version, 8);
    return blob;
  };
  const auto write_version = [&](std::uint64_t version) {
    contents.driver_state = blob_of_version(version);
    contents.rng_state = std::string(20 - std::to_string(version).size(), '0') + std::to_string(version);
    write_checkpoint(file, contents);
  };
  write_version(0);
  // Every version has this size; a file of another size, or a second file, is a write under way
  // (whether the writer uses a temporary file or, wrongly, writes the target in place).
  const std::uintmax_t full_size = fs::file_size(file);
  const auto write_in_progress = [&] {
    std::error_code error;
    return dir.files().size() > 1 || fs::file_size(file, error) != full_size || error;
  };

  std::mt19937 random(2024);
  int kills_mid_write = 0;
  constexpr int k_rounds = 8;
  for (int round = 1; round <= k_rounds; ++round) {
    int written[2];
    REQUIRE(::pipe(written) == 0);
    const std::uint64_t first_version = round * 1000000ull;
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      // The child only writes (no doctest, no OpenMP), one byte down the pipe after each finished
      // checkpoint, until killed; _exit skips the parent's cleanup.
      try {
        for (std::uint64_t version = first_version;; ++version) {
          write_version(version);
          if (::write(written[1], "w", 1) != 1) ::_exit(2);
        }
      } catch (...) {
        ::_exit(1);
      }
    }
    ::close(written[1]);
    char byte;
    REQUIRE(::read(written[0], &byte, 1) == 1);  // one checkpoint of this round is complete
    // Odd rounds kill as soon as a write shows on disk (inside write and fsync), even ones at a
    // random moment of the write cycle.
    if (round % 2 == 1) {
      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (!write_in_progress() && std::chrono::steady_clock::now() < give_up) {
      }
      std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(0, 1000)(random)));
    } else {
      std::this_thread::sleep_for(std::chrono::microseconds(std::uniform_int_distribution<int>(0, 20000)(random)));
    }
    ::kill(child, SIGKILL);
    int status = 0;
    ::waitpid(child, &status, 0);
    ::close(written[0]);
    REQUIRE(WIFSIGNALED(status));  // killed, not exited: none of the child's writes failed
    if (dir.files().size() > 1) ++kills_mid_write;
    for (const std::string& name : dir.files())
      if (name != "chute.ckpt") fs::remove(dir / name);

    CheckpointContents<3> loaded;
    REQUIRE_NOTHROW(loaded = read_checkpoint<3>(file));
    const std::uint64_t version = std::stoull(loaded.rng_state);
    CHECK(version >= first_version);  // one this child wrote, not an older one
    const bool intact = loaded.driver_state == blob_of_version(version);
    CHECK(intact);
  }
  MESSAGE(kills_mid_write << " of " << k_rounds << " kills left a temporary file behind (landed mid-write)");
  CHECK(kills_mid_write > 0);  // the test did kill writers inside the critical window
}

TEST_CASE("cut, damaged, foreign, newer and wrong-dimension files are refused, naming the file and the problem") {
  ScratchDirectory dir("refused");
  Simulation<3> sim = dense_packing<3>();
  sim.run(50);
  const fs::path good = dir / "good.ckpt";
  write_checkpoint(good, capture_checkpoint(sim, "[run]\nsteps = 50\n", "driver", "rng"));
  const std::string bytes = file_bytes(good);
  REQUIRE_NOTHROW(read_checkpoint<3>(good));

  const fs::path cut = dir / "cut.ckpt";
  put_file_bytes(cut, bytes.substr(0, bytes.size() / 2));
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(cut),
                       doctest::Contains(refusal(cut, "truncated: expected " + std::to_string(bytes.size()) +
                                                          " bytes, found " + std::to_string(bytes.size() / 2))
                                             .c_str()),
                       CheckpointError);
  put_file_bytes(cut, bytes.substr(0, 20));
  CHECK_THROWS_WITH_AS(checkpoint_dimension(cut),
                       doctest::Contains(refusal(cut, "truncated: expected at least 40 bytes").c_str()),
                       CheckpointError);

  const fs::path flipped = dir / "flipped.ckpt";
  std::string damaged = bytes;
  damaged[damaged.size() / 2] ^= 0x10;
  put_file_bytes(flipped, damaged);
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(flipped),
                       doctest::Contains(refusal(flipped, "corrupt: checksum mismatch").c_str()), CheckpointError);

  const fs::path text = dir / "chute.toml";
  put_file_bytes(text, "[run]\nsteps = 100\n");
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(text),
                       doctest::Contains(refusal(text, "not a checkpoint (a foreign file").c_str()), CheckpointError);
  CHECK_THROWS_WITH_AS(checkpoint_dimension(text),
                       doctest::Contains(refusal(text, "not a checkpoint").c_str()), CheckpointError);
  CHECK(!looks_like_checkpoint(text));
  CHECK(looks_like_checkpoint(good));
  // Cut inside the magic: still a checkpoint to its readers (chute export names it truncated), as
  // is no empty file.
  const fs::path stub = dir / "stub.ckpt";
  put_file_bytes(stub, bytes.substr(0, 5));
  CHECK(looks_like_checkpoint(stub));
  put_file_bytes(stub, "");
  CHECK(!looks_like_checkpoint(stub));

  // The study's saved form (checkpoint.bin.xz) is named as compressed, with the command that opens it.
  const fs::path compressed = dir / "checkpoint.bin.xz";
  put_file_bytes(compressed, std::string("\xFD" "7zXZ\0\0\x04\xE6\xD6\xB4\x46", 12));
  CHECK(looks_like_checkpoint(compressed));
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(compressed),
                       doctest::Contains(refusal(compressed, "an xz-compressed file").c_str()), CheckpointError);
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(compressed), doctest::Contains("xz -dk"), CheckpointError);

  const fs::path newer = dir / "newer.ckpt";
  std::string version_2 = bytes;
  const std::uint32_t two = 2;
  std::memcpy(version_2.data() + 12, &two, 4);
  put_file_bytes(newer, version_2);
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(newer),
                       doctest::Contains(refusal(newer, "unsupported format version 2 (this build reads version 1)").c_str()),
                       CheckpointError);

  CHECK(checkpoint_dimension(good) == 3);
  CHECK_THROWS_WITH_AS(read_checkpoint<2>(good),
                       doctest::Contains(refusal(good, "wrong dimension: holds a 3D state, not the 2D state").c_str()),
                       CheckpointError);

  const fs::path missing = dir / "missing.ckpt";
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(missing), doctest::Contains(refusal(missing, "cannot be read").c_str()),
                       CheckpointError);
}

TEST_CASE("a checkpoint whose checksum holds is still checked: column lengths and history ids") {
  ScratchDirectory dir("forged");
  Simulation<3> sim = dense_packing<3>();
  sim.run(50);
  const CheckpointContents<3> contents = capture_checkpoint(sim, "", "", "");
  REQUIRE(!contents.resumed.history.empty());
  const std::size_t n = contents.particles.size();
  const fs::path good = dir / "good.ckpt";
  write_checkpoint(good, contents);
  const std::string bytes = file_bytes(good);

  // The writer refuses first, and leaves the existing file as it was.
  CheckpointContents<3> uneven = contents;
  uneven.particles.force_x.push_back(0.0);
  CHECK_THROWS_WITH_AS(write_checkpoint(good, uneven),
                       doctest::Contains(refusal(good, "inconsistent column lengths: column 9 has " +
                                                           std::to_string(n + 1) + " entries")
                                             .c_str()),
                       CheckpointError);
  CheckpointContents<3> ragged_gear = contents;  // a velocity Verlet run: no Gear rows, but one column has some
  ragged_gear.resumed.gear.jerk_y.assign(n, 0.0);
  CHECK_THROWS_WITH_AS(write_checkpoint(good, ragged_gear),
                       doctest::Contains(refusal(good, "inconsistent column lengths: Gear column 4 has " +
                                                           std::to_string(n) + " entries")
                                             .c_str()),
                       CheckpointError);
  CheckpointContents<3> stranger = contents;
  stranger.resumed.history[0].second = ParticleId{999999};
  CHECK_THROWS_WITH_AS(write_checkpoint(good, stranger),
                       doctest::Contains(
                           refusal(good, "history contact 0 names particle id 999999, which is not a particle").c_str()),
                       CheckpointError);
  CHECK(file_bytes(good) == bytes);
  CHECK(dir.files() == std::vector<std::string>{"good.ckpt"});

  // The reader refuses the same things in a file forged with a valid checksum (which also shows
  // that the checksum is the one docs/checkpoint.md describes).
  const fs::path short_column = dir / "short-column.ckpt";
  std::string forged = bytes;
  const std::size_t part = section_body(forged, "PART");  // u32 columns, then column 0: u32, u64, data
  const std::uint64_t fewer = n - 1;
  std::memcpy(forged.data() + part + 8, &fewer, 8);
  forged.erase(part + 16 + fewer * 8, 8);
  std::uint64_t part_length;
  std::memcpy(&part_length, forged.data() + part - 8, 8);
  part_length -= 8;
  std::memcpy(forged.data() + part - 8, &part_length, 8);
  reseal(forged);
  put_file_bytes(short_column, forged);
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(short_column),
                       doctest::Contains(refusal(short_column, "inconsistent column lengths: column 1 has " +
                                                                   std::to_string(n) + " entries, column 0 (pos_x) has " +
                                                                   std::to_string(n - 1))
                                             .c_str()),
                       CheckpointError);

  const fs::path unknown_id = dir / "unknown-id.ckpt";
  forged = bytes;
  const std::uint32_t stranger_id = 4000000000u;
  std::memcpy(forged.data() + section_body(forged, "RESU") + 24, &stranger_id, 4);  // after step, builds, count
  reseal(forged);
  put_file_bytes(unknown_id, forged);
  CHECK_THROWS_WITH_AS(read_checkpoint<3>(unknown_id),
                       doctest::Contains(refusal(unknown_id, "history contact 0 names particle id 4000000000, which "
                                                             "is not a particle")
                                             .c_str()),
                       CheckpointError);
}

TEST_CASE("a failed checkpoint write throws and leaves the existing checkpoint byte-identical") {
  ScratchDirectory dir("unwritable");
  Simulation<3> sim = dense_packing<3>();
  const fs::path file = dir / "chute.ckpt";
  write_checkpoint(file, capture_checkpoint(sim, "old", "old", "old"));
  const std::string before = file_bytes(file);
  const CheckpointContents<3> newer = capture_checkpoint(sim, "new", std::string(std::size_t{1} << 20, 'x'), "new");
  const std::string cannot_write = "cannot write " + file.string();

  SUBCASE("into a read-only directory") {
    fs::permissions(dir.path(), fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read |
                                    fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    // Root ignores directory permissions; the write then runs as the unprivileged uid "nobody".
    const bool as_root = ::geteuid() == 0;
    if (as_root && ::seteuid(65534) != 0) {
      MESSAGE("running as root and cannot drop to uid 65534: read-only directory case skipped");
      return;
    }
    CHECK_THROWS_WITH_AS(write_checkpoint(file, newer), doctest::Contains(cannot_write.c_str()), std::system_error);
    if (as_root) REQUIRE(::seteuid(0) == 0);
  }
  SUBCASE("stopped halfway by the file size limit") {
    // The temporary file grows to 64 KiB, then write() fails with EFBIG (SIGXFSZ ignored).
    rlimit old_limit{};
    ::getrlimit(RLIMIT_FSIZE, &old_limit);
    rlimit small = old_limit;
    small.rlim_cur = 64 * 1024;
    const auto old_handler = ::signal(SIGXFSZ, SIG_IGN);
    ::setrlimit(RLIMIT_FSIZE, &small);
    CHECK_THROWS_WITH_AS(write_checkpoint(file, newer), doctest::Contains((cannot_write + ": writing failed").c_str()),
                         std::system_error);
    ::setrlimit(RLIMIT_FSIZE, &old_limit);
    ::signal(SIGXFSZ, old_handler);
  }
  CHECK(file_bytes(file) == before);
  CHECK(dir.files() == std::vector<std::string>{"chute.ckpt"});  // the temporary file is gone
  REQUIRE_NOTHROW(read_checkpoint<3>(file));
}

TEST_CASE("a checkpoint's values are checked like a config's: radius, mass, frozen flag, image counts, finiteness") {
  ScratchDirectory dir("values");
  Simulation<3> sim = dense_packing<3>();
  sim.run(20);
  const CheckpointContents<3> contents = capture_checkpoint(sim, "", "", "");
  const std::size_t n = contents.particles.size();
  std::size_t mobile = 0;
  while (contents.particles.frozen[mobile]) ++mobile;
  const fs::path good = dir / "good.ckpt";
  write_checkpoint(good, contents);
  const std::string bytes = file_bytes(good);

  // Byte offset of slot `slot` in PART column `column` (docs/checkpoint.md: u32 count, then per
  // column u32 value size, u64 entries, the values; columns 0-18 f64, id and images 4 B, frozen 1 B).
  auto value_at = [&](std::size_t column, std::size_t slot) {
    std::size_t at = section_body(bytes, "PART") + 4;
    auto size_of = [](std::size_t c) -> std::size_t { return c < 19 ? 8 : (c < 22 ? 4 : 1); };
    for (std::size_t c = 0; c < column; ++c) at += 12 + n * size_of(c);
    return at + 12 + slot * size_of(column);
  };
  struct Forgery {
    const char* name;
    std::size_t column;
    std::string value;  // the bytes written at the slot
    const char* refusal;
  };
  auto f64 = [](double v) { return std::string(reinterpret_cast<const char*>(&v), 8); };
  auto i32 = [](std::int32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  const Forgery forgeries[] = {
      {"radius-zero", 15, f64(0.0), "has radius 0.000000 (must be positive)"},
      {"mass-zero", 16, f64(0.0), "has mass 0.000000 (must be positive)"},
      {"frozen-seven", 22, std::string(1, '\7'), "has frozen flag 7 (0 or 1)"},
      {"image-max", 20, i32(std::numeric_limits<std::int32_t>::max()), "beyond 2^30"},
      {"z-infinite", 2, f64(std::numeric_limits<double>::infinity()), "has a non-finite position"},
      {"inverse-mass", 17, f64(2.0), "its inverse mass is not 1 / mass"},
  };
  for (const Forgery& f : forgeries) {
    const std::string forgery = f.name;
    CAPTURE(forgery);
    std::string forged = bytes;
    forged.replace(value_at(f.column, mobile), f.value.size(), f.value);
    reseal(forged);
    const fs::path file = dir / (std::string(f.name) + ".ckpt");
    put_file_bytes(file, forged);
    CHECK_THROWS_WITH_AS(read_checkpoint<3>(file), doctest::Contains(f.refusal), CheckpointError);
  }
  // The writer refuses the same values before touching the disk.
  CheckpointContents<3> bad = contents;
  bad.particles.frozen[mobile] = 7;
  CHECK_THROWS_WITH_AS(write_checkpoint(good, bad), doctest::Contains("has frozen flag 7"), CheckpointError);
  CHECK(file_bytes(good) == bytes);
}

// Disks move in x-z and spin about y, and the 2D step never writes their other columns: a value
// there would stay in every later checkpoint and output, so a 2D state holding one is refused.
TEST_CASE("a 2D checkpoint with a value out of the disks' plane is refused") {
  ScratchDirectory dir("planar");
  Simulation<2> sim = dense_packing<2>();
  sim.run(20);
  const CheckpointContents<2> contents = capture_checkpoint(sim, "", "", "");
  const fs::path file = dir / "disks.ckpt";
  write_checkpoint(file, contents);
  CHECK(read_checkpoint<2>(file).particles.size() == contents.particles.size());
  std::size_t mobile = 0;
  while (contents.particles.frozen[mobile]) ++mobile;
  for (auto column : {&ParticleColumns<2>::pos_y, &ParticleColumns<2>::vel_y, &ParticleColumns<2>::omega_x,
                      &ParticleColumns<2>::omega_z, &ParticleColumns<2>::force_y, &ParticleColumns<2>::torque_x,
                      &ParticleColumns<2>::torque_z}) {
    CheckpointContents<2> bad = contents;
    (bad.particles.*column)[mobile] = 1e-3;
    CHECK_THROWS_WITH_AS(write_checkpoint(dir / "bad.ckpt", bad), doctest::Contains("out of its plane"),
                         CheckpointError);
  }
  // A contact's u_t too: the law's y component is +0 in 2D.
  REQUIRE(!contents.resumed.history.empty());
  CheckpointContents<2> bad = contents;
  bad.resumed.history[0].shear.y = 1e-6;
  CHECK_THROWS_WITH_AS(write_checkpoint(dir / "bad.ckpt", bad), doctest::Contains("u_t out of their plane"),
                       CheckpointError);
}
