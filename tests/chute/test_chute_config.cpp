// The chute driver's configuration: defaults are the paper's scenes, every bad key, type or value
// is refused by name, and the written TOML reads back to the same config.
#include <doctest/doctest.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>

#include "kernel/primitives/exact_text.hpp"
#include "tools/chute/chute_config.hpp"

using namespace dem;

TEST_CASE("an empty config is the paper's 3D Hertz scene; dimension = 2 is the paper's 2D scene") {
  const ChuteConfig three = parse_chute_config("", "empty.toml");
  CHECK(three.scene.dimension == 3);
  CHECK(three.scene.length_x == 18.6);
  CHECK(three.scene.length_y == 9.3);
  CHECK(three.scene.flowing == 8000);
  CHECK(three.contact.shape == ForceShape::hertz);
  CHECK(three.contact.damping_n == 1.25e-4);
  const ChuteConfig two = parse_chute_config("[scene]\ndimension = 2\n", "two.toml");
  CHECK(two.scene.length_x == 100.0);
  CHECK(two.scene.flowing == 10000);
  CHECK(two.scene.base == BaseKind::row);
  CHECK(two.contact_preset_name == "2d-linear");
  CHECK(two.contact.damping_n == 8.375e-5);
}

TEST_CASE("keys and overrides set the values") {
  const ChuteConfig c = parse_chute_config(
      "[run]\ntilt = 22.5\nmode = \"steady\"\n[contact]\npreset = \"3d-linear\"\nmu = 0.3\n", "c.toml",
      {"run.tilt=26", "output.directory=runs/a", "measure.slice_width=0.25"});
  CHECK(c.run.tilt_degrees == 26.0);
  CHECK(c.run.mode == RunMode::steady);
  CHECK(c.contact.shape == ForceShape::linear);
  CHECK(c.contact.mu == 0.3);
  CHECK(c.output.directory == "runs/a");
  CHECK(c.measure.slice_width == 0.25);
}

TEST_CASE("the written TOML reads back to the same config") {
  const ChuteConfig c = parse_chute_config("[scene]\ndimension = 2\nseed = 7\n[run]\ndt = 5e-5\n[contact]\ntau_n = 1e-4\n"
                                           "[output]\nsnapshot_formats = [\"dump\"]\n",
                                           "c.toml");
  const std::string text = to_toml(c);
  const ChuteConfig back = parse_chute_config(text, "written.toml");
  CHECK(to_toml(back) == text);
  CHECK(back.scene.seed == 7);
  CHECK(back.run.dt == 5e-5);
  CHECK(back.contact.damping_n == 1e-4);
  CHECK(!back.output.snapshot_vtu);
  CHECK(back.output.snapshot_dump);
}

TEST_CASE("bad configs are refused with the file, the key and the problem") {
  auto refused = [](const std::string& text, const std::string& fragment) {
    CHECK_THROWS_WITH_AS(parse_chute_config(text, "bad.toml"), doctest::Contains(fragment.c_str()), std::invalid_argument);
  };
  refused("[run]\ntlit = 24\n", "bad.toml:2: run.tlit is not a known key of [run]");
  refused("[runs]\ntilt = 24\n", "'runs' is not a known table");
  refused("[run]\ntilt = \"steep\"\n", "run.tilt must be a number");
  refused("[run]\ntilt = 95\n", "bad.toml:2: run.tilt must be in [0, 90) degrees, got 95");
  refused("[run]\ntilt = 90\n", "run.tilt must be in [0, 90) degrees, got 90");
  refused("[run]\ntilt = -5\n", "run.tilt must be in [0, 90) degrees, got -5");
  refused("[run]\nsteps = 1.5\n", "run.steps must be an integer");
  refused("[run]\nsteps = -3\n", "run.steps must be in [0,");
  refused("[run]\nmode = \"forever\"\n", "run.mode is 'forever', not one of: fixed, steady");
  refused("[scene]\nflowing = 0\n", "scene.flowing must be in [1,");
  refused("[scene]\ndimension = 2\nbase = \"rcp-slice\"\n", "bad.toml:3: scene.base 'rcp-slice' is a 3D base");
  refused("[scene]\nstart = \"data-file\"\n", "scene.data_file must name a LAMMPS data file");
  refused("[contact]\npreset = \"glass\"\n", "unknown contact preset 'glass'");
  refused("[contact]\ngamma_n = 50\n", "bad.toml:2: contact.gamma_n belongs to the LAMMPS parametrisation");
  refused("[contact]\nmu = -1\n", "contact.mu must be in [0,");
  refused("[run]\ndt = 1e-3\n", "run.dt = 0.001 exceeds the safe limit");
  refused("[run]\ntilt = 24\n[run]\ndt = 1\n", "bad.toml:3");  // a table defined twice: a TOML error with its line
  refused("run = 3\n", "'run' must be a table");
  refused("[run]\nsteps = 10\naverage_steps = 20\n", "run.average_steps (20) must be below run.steps (10)");
  refused("[run]\nsteps = 20\naverage_steps = 20\n", "run.average_steps (20) must be below run.steps (20)");
  CHECK_THROWS_WITH_AS(parse_chute_config("", "c.toml", {"run.tilt"}), doctest::Contains("must read table.key=value"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(parse_chute_config("", "c.toml", {"run.tilt=steep"}), doctest::Contains("run.tilt must be a number"),
                       std::invalid_argument);
}

TEST_CASE("a run length the mode does not read is warned about, unless left at its default") {
  auto warned = [](const std::string& text, const std::string& fragment) {
    for (const std::string& w : parse_chute_config(text, "c.toml").warnings)
      if (w.find(fragment) != std::string::npos) return true;
    return false;
  };
  CHECK(warned("[run]\nmode = \"steady\"\nsteps = 1000\n", "run.steps has no effect in steady mode"));
  CHECK(warned("[run]\nmode = \"fixed\"\nmax_steps = 1000\n", "run.max_steps has no effect in a fixed run"));
  CHECK(!warned("[run]\nmode = \"steady\"\nmax_steps = 1000\n", "no effect"));
  // A kick needs a checkpoint start, and a checkpoint start reads its seed only for a kick.
  CHECK(warned("[scene]\nperturb = 1e-3\n", "scene.perturb has no effect: scene.start is not 'checkpoint'"));
  const std::string start = "[scene]\nstart = \"checkpoint\"\ncheckpoint = \"c.bin\"\nseed = 2\n";
  CHECK(warned(start, "scene.seed has no effect: the particles come from the checkpoint and scene.perturb is 0"));
  CHECK(!warned(start + "perturb = 1e-3\n", "scene.seed has no effect"));
  // A config written by `chute config` sets every key, the unread one at its default: no word.
  const std::string full = to_toml(parse_chute_config("[run]\nmode = \"steady\"\n", "c.toml"));
  CHECK(!warned(full, "no effect"));
}

TEST_CASE("a large step runs when explicitly allowed") {
  const ChuteConfig c = parse_chute_config("[run]\ndt = 1e-3\nallow_large_dt = true\n", "c.toml");
  CHECK(c.run.dt == 1e-3);
}

namespace {

// Table -> keys, as `chute config` writes them (every key, from to_toml) ...
std::map<std::string, std::set<std::string>> written_keys(const std::string& toml_text) {
  std::map<std::string, std::set<std::string>> keys;
  std::istringstream in(toml_text);
  std::string line, table;
  while (std::getline(in, line)) {
    if (line.size() > 2 && line.front() == '[') table = line.substr(1, line.size() - 2);
    else if (const auto eq = line.find(" = "); eq != std::string::npos) keys[table].insert(line.substr(0, eq));
  }
  return keys;
}

// ... and as docs/chute.md's key tables list them: under "### `[table]`", rows "| `key`, `key` |".
std::map<std::string, std::set<std::string>> documented_keys(const std::string& markdown) {
  std::map<std::string, std::set<std::string>> keys;
  std::istringstream in(markdown);
  std::string line, table;
  while (std::getline(in, line)) {
    if (line.rfind("### `[", 0) == 0) {
      table = line.substr(6, line.find("]`") - 6);
      continue;
    }
    if (line.rfind("## ", 0) == 0) table.clear();
    if (table.empty() || line.rfind("| `", 0) != 0) continue;
    const std::string cell = line.substr(1, line.find('|', 1) - 1);
    for (std::size_t at = cell.find('`'); at != std::string::npos; at = cell.find('`', cell.find('`', at + 1) + 1))
      keys[table].insert(cell.substr(at + 1, cell.find('`', at + 1) - at - 1));
  }
  return keys;
}

// The keys a resume may change, as docs/chute.md's "A resume may change only ..." sentence lists
// them: `table.key`, or `table.*` for every key of a table.
std::set<std::string> documented_resumable(const std::string& markdown, const std::vector<ConfigKeyName>& declared) {
  std::string flat = markdown;  // the sentence spans lines
  std::replace(flat.begin(), flat.end(), '\n', ' ');
  const auto from = flat.find("A resume may change only");
  REQUIRE(from != std::string::npos);
  const std::string sentence = flat.substr(from, flat.find(").", from) - from);
  std::set<std::string> keys;
  for (std::size_t at = sentence.find('`'); at != std::string::npos; at = sentence.find('`', sentence.find('`', at + 1) + 1)) {
    const std::string name = sentence.substr(at + 1, sentence.find('`', at + 1) - at - 1);
    if (name.size() > 2 && name.substr(name.size() - 2) == ".*") {
      for (const ConfigKeyName& k : declared)
        if (k.table == name.substr(0, name.size() - 2)) keys.insert(k.dotted());
    } else {
      keys.insert(name);
    }
  }
  return keys;
}

std::string docs_text() {
  std::ifstream docs(std::string(DEM_SOURCE_DIR) + "/docs/chute.md");
  REQUIRE(docs);
  std::ostringstream text;
  text << docs.rdbuf();
  return text.str();
}

}  // namespace

TEST_CASE("docs/chute.md documents exactly the declared keys, table by table, and which a resume may change") {
  const std::string text = docs_text();
  const auto documented = documented_keys(text);
  const std::vector<ConfigKeyName> declared_keys = config_keys();
  std::map<std::string, std::set<std::string>> declared;
  std::set<std::string> resumable;
  for (const ConfigKeyName& k : declared_keys) {
    CHECK(declared[k.table].insert(k.name).second);  // declared once
    if (k.resumable) resumable.insert(k.dotted());
  }
  for (const auto& [table, keys] : declared) {
    CAPTURE(table);
    REQUIRE(documented.count(table));
    for (const std::string& key : keys) {
      CAPTURE(key);
      CHECK(documented.at(table).count(key) == 1);
    }
    for (const std::string& key : documented.at(table)) {
      CAPTURE(key);
      CHECK(keys.count(key) == 1);
    }
  }
  CHECK(documented.size() == declared.size());
  CHECK(documented_resumable(text, declared_keys) == resumable);

  // `chute config` writes every declared key a config holds: both parametrisations together
  // hold them all (the 3D default is the paper's, tau_n and tau_s; lammps-chute-* use gamma_n and
  // gamma_t).
  auto written = written_keys(to_toml(parse_chute_config("", "defaults")));
  for (const auto& [table, keys] : written_keys(to_toml(parse_chute_config("", "lammps", {"contact.preset=\"lammps-chute-hooke\""}))))
    written[table].insert(keys.begin(), keys.end());
  CHECK(written == declared);
}

TEST_CASE("a resume may change how long it runs, its speed bound, how it rebuilds its pair table, where it writes, and nothing else") {
  const ChuteConfig stored = parse_chute_config("", "defaults");
  auto resume_with = [&](const std::vector<std::string>& overrides) { check_resume_overrides(stored, overrides); };
  CHECK_NOTHROW(resume_with({"run.steps=30000", "run.max_steps=100", "run.max_speed=200", "run.threads=1", "run.flow_frame=true",
                             "run.cell_order=\"columns\"", "output.directory=x",
                             "output.snapshot_every=100", "output.snapshot_formats=[\"vtu\"]"}));
  CHECK_NOTHROW(resume_with({"output.no_such_key=1"}));  // unknown: the config reader names it
  // A fixed key given its stored value again is no change; numbers compare by value.
  CHECK_NOTHROW(resume_with({"run.tilt=24.0", "run.tilt=24", "contact.mu=" + exact_text(stored.contact.mu),
                             "scene.flowing=" + std::to_string(stored.scene.flowing), "scene.base=\"rcp-slice\"",
                             "scene.base=rcp-slice", "contact.preset=\"3d-hertz\""}));
  const std::string only = "; only run.steps, run.max_steps, run.max_speed, run.threads, run.flow_frame, run.cell_order, "
                           "output.directory, output.checkpoint_every, output.snapshot_every, output.snapshot_formats, "
                           "output.progress_every may)";
  for (const auto& [set, stored_text] : std::vector<std::pair<std::string, std::string>>{
           {"run.tilt=30", "24"}, {"run.dt=1e-5", "0.0001"}, {"contact.mu=0.25", "0.5"}, {"scene.flowing=10", "8000"},
           {"measure.blocks=5", "10"}, {"scene.dimension=2", "3"}, {"contact.preset=\"lammps-chute-hooke\"", "'3d-hertz'"}}) {
    const std::string key = set.substr(0, set.find('=')), value = set.substr(set.find('=') + 1);
    const std::string message = "resume: '" + key + "' cannot change in a resumed run (stored: " + stored_text +
                                ", --set: " + value + only;
    CHECK_THROWS_WITH_AS(resume_with({set}), message.c_str(), std::invalid_argument);
  }
  // A key of the other damping parametrisation, which the stored config does not hold.
  CHECK_THROWS_WITH_AS(resume_with({"contact.gamma_n=50"}), doctest::Contains("(stored: not set, --set: 50;"),
                       std::invalid_argument);
}
