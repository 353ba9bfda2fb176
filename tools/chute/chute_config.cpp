#include "tools/chute/chute_config.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <functional>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

#include "kernel/primitives/exact_text.hpp"

namespace dem {
namespace {

// Reads one table's keys, remembering which it used, so that whatever is left over is an unknown
// key (a typo must not silently leave a default in place).
class TableReader {
 public:
  TableReader(const toml::table* table, std::string name, std::string source)
      : table_(table), name_(std::move(name)), source_(std::move(source)) {}

  bool has(const std::string& key) const { return table_ && table_->contains(key); }
  // The key's node (null when the table does not set it): what a check joining keys names the line of.
  const toml::node* at(const std::string& key) const { return table_ ? table_->get(key) : nullptr; }

  void read(const std::string& key, double& out, double min, double max, bool min_open = false) {
    const toml::node* node = take(key);
    if (!node) return;
    if (!node->is_number()) fail(key, "must be a number", node);
    const double v = node->value<double>().value();
    if (!std::isfinite(v) || v < min || v > max || (min_open && v == min))
      fail(key, "must be in " + std::string(min_open ? "(" : "[") + exact_text(min) + ", " + exact_text(max) + "], got " + exact_text(v),
           node);
    out = v;
  }

  template <class Integer>
  void read(const std::string& key, Integer& out, std::int64_t min, std::int64_t max) {
    const toml::node* node = take(key);
    if (!node) return;
    if (!node->is_integer()) fail(key, "must be an integer", node);
    const std::int64_t v = node->value<std::int64_t>().value();
    if (v < min || v > max)
      fail(key, "must be in [" + std::to_string(min) + ", " + std::to_string(max) + "], got " + std::to_string(v), node);
    out = static_cast<Integer>(v);
  }

  void read(const std::string& key, bool& out) {
    const toml::node* node = take(key);
    if (!node) return;
    if (!node->is_boolean()) fail(key, "must be true or false", node);
    out = node->value<bool>().value();
  }

  void read(const std::string& key, std::string& out) {
    const toml::node* node = take(key);
    if (!node) return;
    if (!node->is_string()) fail(key, "must be a string", node);
    out = node->value<std::string>().value();
  }

  // A string naming one of `choices`; returns its index.
  template <class Enum>
  void read_choice(const std::string& key, Enum& out, const std::vector<std::pair<std::string, Enum>>& choices) {
    const toml::node* node = take(key);
    if (!node) return;
    std::string known;
    for (const auto& [text, value] : choices) known += (known.empty() ? "" : ", ") + text;
    if (!node->is_string()) fail(key, "must be a string, one of: " + known, node);
    const std::string v = node->value<std::string>().value();
    for (const auto& [text, value] : choices)
      if (text == v) {
        out = value;
        return;
      }
    fail(key, "is '" + v + "', not one of: " + known, node);
  }

  void read_strings(const std::string& key, std::vector<std::string>& out) {
    const toml::node* node = take(key);
    if (!node) return;
    const toml::array* array = node->as_array();
    if (!array) fail(key, "must be an array of strings", node);
    out.clear();
    for (const toml::node& item : *array) {
      if (!item.is_string()) fail(key, "must be an array of strings", &item);
      out.push_back(item.value<std::string>().value());
    }
  }

  // Every key of the table must have been read.
  void finish(const std::set<std::string>& allowed_elsewhere = {}) const {
    if (!table_) return;
    for (const auto& [key, node] : *table_) {
      const std::string k(key.str());
      if (!used_.count(k) && !allowed_elsewhere.count(k)) fail(k, "is not a known key of [" + name_ + "]", &node);
    }
  }

  [[noreturn]] void fail(const std::string& key, const std::string& what, const toml::node* node) const {
    std::string where = source_;
    if (node && node->source().begin.line > 0) where += ":" + std::to_string(node->source().begin.line);
    throw std::invalid_argument(where + ": " + name_ + "." + key + " " + what);
  }

 private:
  const toml::node* take(const std::string& key) {
    used_.insert(key);
    return table_ ? table_->get(key) : nullptr;
  }

  const toml::table* table_;
  std::string name_, source_;
  std::set<std::string> used_;
};

const toml::table* subtable(const toml::table& root, const std::string& name, const std::string& source) {
  const toml::node* node = root.get(name);
  if (!node) return nullptr;
  if (!node->is_table())
    throw std::invalid_argument(source + ": '" + name + "' must be a table ([" + name + "]), not a value");
  return node->as_table();
}

// "table.key=value": the value is TOML (numbers bare, strings quoted; a bare word is taken as a string).
// An override's value as TOML, in a table under "v" (a bare word is read as a string).
toml::table override_value(const std::string& assignment, const std::string& value) {
  try {
    return toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    try {
      return toml::parse("v = \"" + value + "\"");
    } catch (const toml::parse_error& e) {
      throw std::invalid_argument("override '" + assignment + "': cannot read the value: " + std::string(e.description()));
    }
  }
}

// Whether two TOML values say the same: numbers by value (24 and 24.0 alike), arrays item by item.
bool same_value(const toml::node& a, const toml::node& b) {
  if (a.is_number() && b.is_number()) return a.value<double>() == b.value<double>();
  if (a.is_array() && b.is_array()) {
    const toml::array &x = *a.as_array(), &y = *b.as_array();
    if (x.size() != y.size()) return false;
    for (std::size_t i = 0; i < x.size(); ++i)
      if (!same_value(x[i], y[i])) return false;
    return true;
  }
  if (a.is_string() && b.is_string()) return a.value<std::string>() == b.value<std::string>();
  if (a.is_boolean() && b.is_boolean()) return a.value<bool>() == b.value<bool>();
  return false;
}

void apply_override(toml::table& root, const std::string& assignment) {
  const auto eq = assignment.find('=');
  const auto dot = assignment.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq)
    throw std::invalid_argument("override '" + assignment + "' must read table.key=value (e.g. run.tilt=26)");
  const std::string table = assignment.substr(0, dot), key = assignment.substr(dot + 1, eq - dot - 1);
  const toml::table parsed = override_value(assignment, assignment.substr(eq + 1));
  toml::node* existing = root.get(table);
  if (existing && !existing->is_table())
    throw std::invalid_argument("override '" + assignment + "': '" + table + "' is not a table");
  if (!existing) root.insert(table, toml::table{});
  toml::table& target = *root.get(table)->as_table();
  target.insert_or_assign(key, *parsed.get("v"));
}

const std::vector<std::pair<std::string, BaseKind>> k_bases = {{"rcp-slice", BaseKind::rcp_slice}, {"row", BaseKind::row}};
const std::vector<std::pair<std::string, StartKind>> k_starts = {
    {"loose", StartKind::loose}, {"data-file", StartKind::data_file}, {"checkpoint", StartKind::checkpoint}};
const std::vector<std::pair<std::string, RunMode>> k_modes = {{"fixed", RunMode::fixed}, {"steady", RunMode::steady}};
const std::vector<std::pair<std::string, Integrator>> k_integrators = {
    {"velocity-verlet", Integrator::velocity_verlet}, {"gear3", Integrator::gear3}};
const std::vector<std::pair<std::string, CellOrder>>& k_cell_orders = cell_order_names();
const std::vector<std::pair<std::string, ForceShape>> k_shapes = {{"linear", ForceShape::linear},
                                                                  {"hertz", ForceShape::hertz}};

template <class Enum>
std::string name_of(Enum value, const std::vector<std::pair<std::string, Enum>>& choices) {
  for (const auto& [text, v] : choices)
    if (v == value) return text;
  return "?";
}

constexpr std::int64_t k_max_count = std::numeric_limits<std::int64_t>::max();

std::string quoted(const std::string& text) {
  std::ostringstream q;
  q << toml::value<std::string>(text);
  return q.str();
}

// One key, declared once: its name, whether a resume may change it, how it is read (type, range,
// checks) and how it is written back (a TOML value).
struct KeyDeclaration {
  ConfigKeyName key;
  std::function<void(TableReader&, ChuteConfig&)> read;
  std::function<std::string(const ChuteConfig&)> write;
  // Whether this config holds the key (the damping keys belong to one parametrisation each).
  std::function<bool(const ChuteConfig&)> held = [](const ChuteConfig&) { return true; };
};

enum class Resume { fixed, may_change };

// The factories below take `get`, a generic lambda from the config to the member
// ([](auto& c) -> auto& { return c.run.dt; }), so that one accessor serves reading and writing.
template <class Get>
KeyDeclaration real_key(const char* table, const char* name, Get get, double min, double max, bool min_open = false,
                        Resume resume = Resume::fixed) {
  return {{table, name, resume == Resume::may_change},
          [=](TableReader& t, ChuteConfig& c) { t.read(name, get(c), min, max, min_open); },
          [=](const ChuteConfig& c) { return exact_text(get(c)); }};
}

template <class Get>
KeyDeclaration count_key(const char* table, const char* name, Get get, std::int64_t min, std::int64_t max,
                         Resume resume = Resume::fixed) {
  return {{table, name, resume == Resume::may_change},
          [=](TableReader& t, ChuteConfig& c) { t.read(name, get(c), min, max); },
          [=](const ChuteConfig& c) { return std::to_string(get(c)); }};
}

template <class Get>
KeyDeclaration flag_key(const char* table, const char* name, Get get, Resume resume = Resume::fixed) {
  return {{table, name, resume == Resume::may_change}, [=](TableReader& t, ChuteConfig& c) { t.read(name, get(c)); },
          [=](const ChuteConfig& c) { return std::string(get(c) ? "true" : "false"); }};
}

template <class Get>
KeyDeclaration text_key(const char* table, const char* name, Get get, Resume resume = Resume::fixed) {
  return {{table, name, resume == Resume::may_change}, [=](TableReader& t, ChuteConfig& c) { t.read(name, get(c)); },
          [=](const ChuteConfig& c) { return quoted(get(c)); }};
}

template <class Get, class Enum>
KeyDeclaration choice_key(const char* table, const char* name, Get get,
                          const std::vector<std::pair<std::string, Enum>>& choices, Resume resume = Resume::fixed) {
  return {{table, name, resume == Resume::may_change}, [=](TableReader& t, ChuteConfig& c) { t.read_choice(name, get(c), choices); },
          [=](const ChuteConfig& c) { return "\"" + name_of(get(c), choices) + "\""; }};
}

bool paper_parametrisation(const ChuteConfig& c) { return c.contact.parametrization == Parametrization::paper; }

// A damping key: the parametrisation's own quantity, so that a number cannot be misread; the
// other parametrisation's keys are refused by name.
KeyDeclaration damping_key(const char* name, bool paper, double ContactModel::*member) {
  KeyDeclaration d{{"contact", name, false},
                   [=](TableReader& t, ChuteConfig& c) {
                     if (paper_parametrisation(c) == paper) {
                       t.read(name, c.contact.*member, 0.0, 1e15);
                     } else if (t.has(name)) {
                       t.fail(name, std::string("belongs to the ") + (paper ? "paper" : "LAMMPS") +
                                        " parametrisation; preset '" + c.contact_preset_name + "' uses " +
                                        (paper ? "gamma_n, gamma_t" : "tau_n, tau_s"),
                              t.at(name));
                     }
                   },
                   [=](const ChuteConfig& c) { return exact_text(c.contact.*member); }};
  d.held = [=](const ChuteConfig& c) { return paper_parametrisation(c) == paper; };
  return d;
}

// Every key of a config, table by table, in the order they are read and written.
const std::vector<KeyDeclaration>& declarations() {
  static const std::vector<KeyDeclaration> keys = [] {
    std::vector<KeyDeclaration> k;
    // [scene]
    k.push_back(count_key("scene", "dimension", [](auto& c) -> auto& { return c.scene.dimension; }, 2, 3));
    k.push_back(real_key("scene", "length_x", [](auto& c) -> auto& { return c.scene.length_x; }, 0.0, 1e6, true));
    k.push_back(real_key("scene", "length_y", [](auto& c) -> auto& { return c.scene.length_y; }, 0.0, 1e6, true));
    k.push_back(count_key("scene", "flowing", [](auto& c) -> auto& { return c.scene.flowing; }, 1, 100000000));
    k.push_back(choice_key("scene", "base", [](auto& c) -> auto& { return c.scene.base; }, k_bases));
    k.push_back(real_key("scene", "base_thickness", [](auto& c) -> auto& { return c.scene.base_thickness; }, 0.0, 100.0, true));
    k.push_back(real_key("scene", "base_diameter", [](auto& c) -> auto& { return c.scene.base_diameter; }, 0.0, 100.0, true));
    KeyDeclaration loose = real_key("scene", "loose_packing_fraction",
                                    [](auto& c) -> auto& { return c.scene.loose_packing_fraction; }, 0.0, 0.5, true);
    // Random insertion jams near 0.38 (3D) and 0.55 (2D); the scene builder stops short of that.
    loose.read = [](TableReader& t, ChuteConfig& c) {
      t.read("loose_packing_fraction", c.scene.loose_packing_fraction, 0.0, c.scene.dimension == 3 ? 0.35 : 0.5, true);
    };
    k.push_back(loose);
    k.push_back(count_key("scene", "seed", [](auto& c) -> auto& { return c.scene.seed; }, 0, k_max_count));
    k.push_back(choice_key("scene", "start", [](auto& c) -> auto& { return c.scene.start; }, k_starts));
    k.push_back(text_key("scene", "data_file", [](auto& c) -> auto& { return c.scene.data_file; }));
    k.push_back(count_key("scene", "frozen_type", [](auto& c) -> auto& { return c.scene.frozen_type; }, 1, 1000000));
    k.push_back(text_key("scene", "checkpoint", [](auto& c) -> auto& { return c.scene.checkpoint; }));
    k.push_back(count_key("scene", "stack", [](auto& c) -> auto& { return c.scene.stack; }, 1, 64));
    k.push_back(real_key("scene", "perturb", [](auto& c) -> auto& { return c.scene.perturb; }, 0.0, 1.0));
    // [contact]: the preset first, then any keys over it.
    KeyDeclaration preset = text_key("contact", "preset", [](auto& c) -> auto& { return c.contact_preset_name; });
    preset.read = [](TableReader& t, ChuteConfig& c) {
      t.read("preset", c.contact_preset_name);
      try {
        c.contact = contact_preset(c.contact_preset_name);
      } catch (const std::invalid_argument& e) {
        t.fail("preset", e.what(), t.at("preset"));
      }
    };
    k.push_back(preset);
    k.push_back(choice_key("contact", "shape", [](auto& c) -> auto& { return c.contact.shape; }, k_shapes));
    k.push_back(real_key("contact", "k_n", [](auto& c) -> auto& { return c.contact.k_n; }, 0.0, 1e15, true));
    k.push_back(real_key("contact", "k_t", [](auto& c) -> auto& { return c.contact.k_t; }, 0.0, 1e15));
    k.push_back(real_key("contact", "mu", [](auto& c) -> auto& { return c.contact.mu; }, 0.0, 1e3));
    k.push_back(damping_key("tau_n", true, &ContactModel::damping_n));
    k.push_back(damping_key("tau_s", true, &ContactModel::damping_t));
    k.push_back(damping_key("gamma_n", false, &ContactModel::damping_n));
    k.push_back(damping_key("gamma_t", false, &ContactModel::damping_t));
    // [run]
    KeyDeclaration tilt = real_key("run", "tilt", [](auto& c) -> auto& { return c.run.tilt_degrees; }, 0.0, 90.0);
    tilt.read = [](TableReader& t, ChuteConfig& c) {
      t.read("tilt", c.run.tilt_degrees, -std::numeric_limits<double>::max(), std::numeric_limits<double>::max());
      if (!(c.run.tilt_degrees >= 0.0 && c.run.tilt_degrees < 90.0))
        t.fail("tilt", "must be in [0, 90) degrees, got " + exact_text(c.run.tilt_degrees), t.at("tilt"));
    };
    k.push_back(tilt);
    k.push_back(real_key("run", "dt", [](auto& c) -> auto& { return c.run.dt; }, 0.0, 1.0, true));
    k.push_back(choice_key("run", "integrator", [](auto& c) -> auto& { return c.run.integrator; }, k_integrators));
    k.push_back(flag_key("run", "allow_large_dt", [](auto& c) -> auto& { return c.run.allow_unstable_dt; }));
    k.push_back(choice_key("run", "mode", [](auto& c) -> auto& { return c.run.mode; }, k_modes));
    k.push_back(count_key("run", "steps", [](auto& c) -> auto& { return c.run.steps; }, 0, k_max_count, Resume::may_change));
    k.push_back(count_key("run", "max_steps", [](auto& c) -> auto& { return c.run.max_steps; }, 1, k_max_count,
                          Resume::may_change));
    k.push_back(count_key("run", "window_steps", [](auto& c) -> auto& { return c.run.window_steps; }, 1, k_max_count));
    k.push_back(count_key("run", "average_steps", [](auto& c) -> auto& { return c.run.average_steps; }, 0, k_max_count));
    // Read by the detector at every window: a deep layer's steady speed may need a higher one.
    k.push_back(real_key("run", "max_speed", [](auto& c) -> auto& { return c.run.max_speed; }, 0.0, 1e6, true,
                         Resume::may_change));
    k.push_back(count_key("run", "threads", [](auto& c) -> auto& { return c.run.threads; }, 0, 4096, Resume::may_change));
    // Only when the pair table is rebuilt: the contacts of every step are the same either way.
    k.push_back(flag_key("run", "flow_frame", [](auto& c) -> auto& { return c.run.flow_frame; }, Resume::may_change));
    // Read at every rebuild: a resume that changes it changes the slot order, so the summation order.
    k.push_back(choice_key("run", "cell_order", [](auto& c) -> auto& { return c.run.cell_order; }, k_cell_orders,
                           Resume::may_change));
    // [measure]
    k.push_back(real_key("measure", "slice_width", [](auto& c) -> auto& { return c.measure.slice_width; }, 0.0, 1000.0, true));
    k.push_back(count_key("measure", "sample_every", [](auto& c) -> auto& { return c.measure.sample_every; }, 1, k_max_count));
    k.push_back(count_key("measure", "blocks", [](auto& c) -> auto& { return c.measure.blocks; }, 2, 10000));
    KeyDeclaration guard =
        real_key("measure", "overlap_guard", [](auto& c) -> auto& { return c.measure.overlap_guard; }, 0.0, 1.0, true);
    // The kernel's guard takes a fraction below 1 (an overlap of a whole contact diameter is no contact).
    guard.read = [](TableReader& t, ChuteConfig& c) {
      t.read("overlap_guard", c.measure.overlap_guard, 0.0, 1.0, true);
      if (c.measure.overlap_guard >= 1.0)
        t.fail("overlap_guard", "must be below 1, got " + exact_text(c.measure.overlap_guard), t.at("overlap_guard"));
    };
    k.push_back(guard);
    // [output]: a resume may change every key.
    KeyDeclaration directory =
        text_key("output", "directory", [](auto& c) -> auto& { return c.output.directory; }, Resume::may_change);
    directory.read = [](TableReader& t, ChuteConfig& c) {
      t.read("directory", c.output.directory);
      if (c.output.directory.empty()) t.fail("directory", "must not be empty", t.at("directory"));
    };
    k.push_back(directory);
    k.push_back(count_key("output", "checkpoint_every", [](auto& c) -> auto& { return c.output.checkpoint_every; }, 0,
                          k_max_count, Resume::may_change));
    k.push_back(count_key("output", "snapshot_every", [](auto& c) -> auto& { return c.output.snapshot_every; }, 0,
                          k_max_count, Resume::may_change));
    k.push_back({{"output", "snapshot_formats", true},
                 [](TableReader& t, ChuteConfig& c) {
                   if (!t.has("snapshot_formats")) return;
                   std::vector<std::string> formats;
                   t.read_strings("snapshot_formats", formats);
                   c.output.snapshot_vtu = c.output.snapshot_dump = false;
                   for (const std::string& f : formats) {
                     if (f == "vtu") c.output.snapshot_vtu = true;
                     else if (f == "dump") c.output.snapshot_dump = true;
                     else t.fail("snapshot_formats", "has '" + f + "', not one of: vtu, dump", t.at("snapshot_formats"));
                   }
                 },
                 [](const ChuteConfig& c) {
                   return std::string("[") + (c.output.snapshot_vtu ? "\"vtu\"" : "") +
                          (c.output.snapshot_vtu && c.output.snapshot_dump ? ", " : "") +
                          (c.output.snapshot_dump ? "\"dump\"" : "") + "]";
                 }});
    k.push_back(count_key("output", "progress_every", [](auto& c) -> auto& { return c.output.progress_every; }, 1,
                          k_max_count, Resume::may_change));
    return k;
  }();
  return keys;
}

constexpr const char* k_tables[] = {"scene", "contact", "run", "measure", "output"};

// The checks that join keys of one table, after all of them are read.
void check_table(const std::string& table, TableReader& t, ChuteConfig& c, ConfigUse use) {
  if (table == "scene") {
    const SceneConfig& s = c.scene;
    if (s.dimension == 2 && s.base == BaseKind::rcp_slice) t.fail("base", "'rcp-slice' is a 3D base; 2D uses 'row'", t.at("base"));
    if (s.dimension == 3 && s.base == BaseKind::row) t.fail("base", "'row' is a 2D base; 3D uses 'rcp-slice'", t.at("base"));
    if (s.start == StartKind::data_file && s.data_file.empty())
      t.fail("data_file", "must name a LAMMPS data file when start = 'data-file'", t.at("data_file"));
    if (s.start == StartKind::checkpoint && s.checkpoint.empty())
      t.fail("checkpoint", "must name a checkpoint file when start = 'checkpoint'", t.at("checkpoint"));
  } else if (table == "contact") {
    try {
      c.contact.validate();
    } catch (const std::invalid_argument& e) {
      t.fail("preset", std::string("gives an invalid model: ") + e.what(), t.at("preset"));
    }
  } else if (table == "run" && use == ConfigUse::start) {
    // The averaging starts at a sample after step run.steps - average_steps, and no sample is
    // taken at step 0: a fixed run must develop for at least one step before it averages.
    const RunConfig& r = c.run;
    if (r.mode == RunMode::fixed && r.average_steps > 0 && r.average_steps >= r.steps)
      t.fail("average_steps",
             "(" + std::to_string(r.average_steps) + ") must be below run.steps (" + std::to_string(r.steps) +
                 ") in a fixed run: averaging begins at a sample after the first step (0 averages nothing)",
             t.at("average_steps"));
  }
}

// Keys the file sets that the scene it describes does not use: said aloud rather than ignored.
// A key left at its default is not worth a word (a config written by `chute config` sets them all).
std::vector<std::string> unused_scene_keys(const TableReader& t, const ChuteConfig& c, const ChuteConfig& defaults) {
  auto changed = [&](const std::string& name) {
    for (const KeyDeclaration& d : declarations())
      if (d.key.table == "scene" && d.key.name == name) return d.write(c) != d.write(defaults);
    throw std::logic_error("scene." + name + " is not a declared key");
  };
  const SceneConfig& s = c.scene;
  std::vector<std::string> unused;
  auto note = [&](const char* key, const std::string& why) {
    if (t.has(key) && changed(key)) unused.push_back(std::string("scene.") + key + " has no effect: " + why);
  };
  if (s.start != StartKind::loose) {
    const std::string why = s.start == StartKind::checkpoint ? "the particles and the box come from the checkpoint"
                                                             : "the particles and the box come from the data file";
    for (const char* key : {"length_x", "length_y", "flowing", "base", "base_thickness", "base_diameter",
                            "loose_packing_fraction"})
      note(key, why);
    if (s.start != StartKind::checkpoint || s.perturb == 0.0)
      note("seed", s.start == StartKind::checkpoint ? "the particles come from the checkpoint and scene.perturb is 0"
                                                    : why);
  } else {
    if (s.dimension == 3) note("base_diameter", "it sizes the 2D row base; the 3D base is an rcp-slice");
    if (s.dimension == 2) note("base_thickness", "it sizes the 3D rcp-slice; the 2D base is a row");
    if (s.dimension == 2) note("length_y", "a 2D cell has no y extent");
  }
  if (s.start != StartKind::data_file) note("data_file", "scene.start is not 'data-file'");
  if (s.start != StartKind::data_file) note("frozen_type", "scene.start is not 'data-file'");
  if (s.start != StartKind::checkpoint) note("checkpoint", "scene.start is not 'checkpoint'");
  if (s.start != StartKind::checkpoint) note("stack", "scene.start is not 'checkpoint'");
  if (s.start != StartKind::checkpoint) note("perturb", "scene.start is not 'checkpoint'");
  return unused;
}

// The run length a mode does not read, set away from its default: said aloud rather than ignored.
std::vector<std::string> unused_run_keys(const TableReader& t, const ChuteConfig& c, const ChuteConfig& defaults) {
  std::vector<std::string> unused;
  if (c.run.mode == RunMode::steady && t.has("steps") && c.run.steps != defaults.run.steps)
    unused.push_back("run.steps has no effect in steady mode: run.max_steps bounds its search for a steady state "
                     "(run.mode = \"fixed\" runs exactly run.steps)");
  if (c.run.mode == RunMode::fixed && t.has("max_steps") && c.run.max_steps != defaults.run.max_steps)
    unused.push_back("run.max_steps has no effect in a fixed run: run.steps is its length");
  return unused;
}

// A step that resolves a collision in fewer than 20 steps is refused (velocity Verlet goes unstable
// near 0.64 of the contact time, and e_n is already off by percents well before). The contact time
// is pi / omega_0 of the stiffest contact between two flowing particles (d = m = 1).
void check_time_step(const ChuteConfig& c, const std::string& source) {
  const double stability_limit = velocity_verlet_dt_limit(c.contact, c.scene.dimension, 1.0, 0.5);
  const double contact_time = 0.5 * 3.14159265358979323846 * stability_limit;
  const double safe = contact_time / 20.0;
  if (c.run.dt > safe && !c.run.allow_unstable_dt)
    throw std::invalid_argument(source + ": run.dt = " + exact_text(c.run.dt) + " exceeds the safe limit " + exact_text(safe) +
                                " (1/20 of the contact time " + exact_text(contact_time) +
                                " of the stiffest contact); set run.allow_large_dt = true to run it anyway");
}

// Everything happens at samples, so every interval is a whole number of them; the averaging
// window is a whole number of blocks, and a detector window is 10 blocks of samples.
void check_schedule(const ChuteConfig& c, const std::string& source) {
  const std::uint64_t every = c.measure.sample_every;
  auto multiple = [&](const char* key, std::uint64_t value, std::uint64_t of, const std::string& of_text) {
    if (value % of != 0)
      throw std::invalid_argument(source + ": " + key + " = " + std::to_string(value) + " must be a multiple of " +
                                  of_text + " (" + std::to_string(of) + ")");
  };
  multiple("run.steps", c.run.steps, every, "measure.sample_every");
  multiple("run.max_steps", c.run.max_steps, every, "measure.sample_every");
  multiple("run.window_steps", c.run.window_steps, 10 * every, "10 measure.sample_every");
  multiple("run.average_steps", c.run.average_steps, c.measure.blocks * every, "measure.blocks * measure.sample_every");
  multiple("output.checkpoint_every", c.output.checkpoint_every, every, "measure.sample_every");
  multiple("output.snapshot_every", c.output.snapshot_every, every, "measure.sample_every");
}

// The paper's 2D scene differs from the 3D one in more than the dimension; unset keys follow it.
ChuteConfig defaults_for(int dimension) {
  ChuteConfig c;
  if (dimension == 2) {
    c.scene.dimension = 2;
    c.scene.length_x = 100.0;
    c.scene.length_y = 1.0;
    c.scene.flowing = 10000;
    c.scene.base = BaseKind::row;
    c.contact_preset_name = "2d-linear";
    c.contact = contact_preset("2d-linear");
  }
  return c;
}

}  // namespace

ChuteConfig parse_chute_config(const std::string& toml_text, const std::string& source_name,
                               const std::vector<std::string>& overrides, ConfigUse use) {
  toml::table root;
  try {
    root = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    throw std::invalid_argument(source_name + ":" + std::to_string(e.source().begin.line) + ": " +
                                std::string(e.description()));
  }
  for (const std::string& o : overrides) apply_override(root, o);
  for (const auto& [key, node] : root) {
    const std::string k(key.str());
    if (k != "scene" && k != "contact" && k != "run" && k != "measure" && k != "output")
      throw std::invalid_argument(source_name + ": '" + k +
                                  "' is not a known table (known: [scene], [contact], [run], [measure], [output])");
  }
  int dimension = 3;
  TableReader(subtable(root, "scene", source_name), "scene", source_name).read("dimension", dimension, 2, 3);
  ChuteConfig c = defaults_for(dimension);
  for (const std::string table : k_tables) {
    TableReader reader(subtable(root, table, source_name), table, source_name);
    for (const KeyDeclaration& d : declarations())
      if (d.key.table == table) d.read(reader, c);
    check_table(table, reader, c, use);
    reader.finish();
    if (table == "scene") c.warnings = unused_scene_keys(reader, c, defaults_for(dimension));
    if (table == "run")
      for (std::string& w : unused_run_keys(reader, c, defaults_for(dimension))) c.warnings.push_back(std::move(w));
  }
  if (root.empty())
    c.warnings.push_back(source_name + " sets no key: the paper's " + std::to_string(dimension) + "D scene, every key at its default");
  check_time_step(c, source_name);
  check_schedule(c, source_name);
  return c;
}

std::string to_toml(const ChuteConfig& c) {
  std::string text;
  for (const std::string table : k_tables) {
    text += (text.empty() ? "[" : "\n[") + table + "]\n";
    for (const KeyDeclaration& d : declarations())
      if (d.key.table == table && d.held(c)) text += d.key.name + " = " + d.write(c) + "\n";
  }
  return text;
}

std::vector<ConfigKeyName> config_keys() {
  std::vector<ConfigKeyName> keys;
  for (const KeyDeclaration& d : declarations()) keys.push_back(d.key);
  return keys;
}

std::string resumable_keys() {
  std::string may_change;
  for (const KeyDeclaration& d : declarations())
    if (d.key.resumable) may_change += (may_change.empty() ? "" : ", ") + d.key.dotted();
  return may_change;
}

void check_resume_overrides(const ChuteConfig& stored, const std::vector<std::string>& overrides) {
  for (const std::string& o : overrides) {
    const auto eq = o.find('=');
    const std::string key = o.substr(0, eq);
    for (const KeyDeclaration& d : declarations()) {
      if (d.key.dotted() != key || d.key.resumable || eq == std::string::npos) continue;
      // The stored value given again changes nothing: a script may pass its run's --set to both.
      const std::string given = o.substr(eq + 1);
      if (d.held(stored) && same_value(*override_value(o, given).get("v"), *override_value(o, d.write(stored)).get("v")))
        continue;
      throw std::invalid_argument("resume: '" + key + "' cannot change in a resumed run (stored: " +
                                  (d.held(stored) ? d.write(stored) : std::string("not set")) + ", --set: " + given +
                                  "; only " + resumable_keys() + " may)");
    }
  }
}

}  // namespace dem
