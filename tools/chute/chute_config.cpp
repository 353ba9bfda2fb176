#include "tools/chute/chute_config.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <limits>
#include <map>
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
void apply_override(toml::table& root, const std::string& assignment) {
  const auto eq = assignment.find('=');
  const auto dot = assignment.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq)
    throw std::invalid_argument("override '" + assignment + "' must read table.key=value (e.g. run.tilt=26)");
  const std::string table = assignment.substr(0, dot), key = assignment.substr(dot + 1, eq - dot - 1);
  std::string value = assignment.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    try {
      parsed = toml::parse("v = \"" + value + "\"");
    } catch (const toml::parse_error& e) {
      throw std::invalid_argument("override '" + assignment + "': cannot read the value: " + std::string(e.description()));
    }
  }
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
const std::vector<std::pair<std::string, ForceShape>> k_shapes = {{"linear", ForceShape::linear},
                                                                  {"hertz", ForceShape::hertz}};

template <class Enum>
std::string name_of(Enum value, const std::vector<std::pair<std::string, Enum>>& choices) {
  for (const auto& [text, v] : choices)
    if (v == value) return text;
  return "?";
}

constexpr std::int64_t k_max_count = std::numeric_limits<std::int64_t>::max();

void read_scene(TableReader& t, SceneConfig& s) {
  t.read("dimension", s.dimension, 2, 3);
  t.read("length_x", s.length_x, 0.0, 1e6, true);
  t.read("length_y", s.length_y, 0.0, 1e6, true);
  t.read("flowing", s.flowing, 1, 100000000);
  t.read_choice("base", s.base, k_bases);
  t.read("base_thickness", s.base_thickness, 0.0, 100.0, true);
  t.read("base_diameter", s.base_diameter, 0.0, 100.0, true);
  // Random insertion jams near 0.38 (3D) and 0.55 (2D); the scene builder stops short of that.
  t.read("loose_packing_fraction", s.loose_packing_fraction, 0.0, s.dimension == 3 ? 0.35 : 0.5, true);
  t.read("seed", s.seed, 0, k_max_count);
  t.read_choice("start", s.start, k_starts);
  t.read("data_file", s.data_file);
  t.read("frozen_type", s.frozen_type, 1, 1000000);
  t.read("checkpoint", s.checkpoint);
  if (s.dimension == 2 && s.base == BaseKind::rcp_slice) t.fail("base", "'rcp-slice' is a 3D base; 2D uses 'row'", nullptr);
  if (s.dimension == 3 && s.base == BaseKind::row) t.fail("base", "'row' is a 2D base; 3D uses 'rcp-slice'", nullptr);
  if (s.start == StartKind::data_file && s.data_file.empty())
    t.fail("data_file", "must name a LAMMPS data file when start = 'data-file'", nullptr);
  if (s.start == StartKind::checkpoint && s.checkpoint.empty())
    t.fail("checkpoint", "must name a checkpoint file when start = 'checkpoint'", nullptr);
}

// Keys the file sets that the scene it describes does not use: said aloud rather than ignored.
// A key left at its default is not worth a word (a config written by `chute config` sets them all).
std::vector<std::string> unused_scene_keys(const TableReader& t, const SceneConfig& s, const SceneConfig& d) {
  const std::map<std::string, bool> changed = {
      {"length_x", s.length_x != d.length_x}, {"length_y", s.length_y != d.length_y}, {"flowing", s.flowing != d.flowing},
      {"base", s.base != d.base}, {"base_thickness", s.base_thickness != d.base_thickness},
      {"base_diameter", s.base_diameter != d.base_diameter},
      {"loose_packing_fraction", s.loose_packing_fraction != d.loose_packing_fraction}, {"seed", s.seed != d.seed},
      {"data_file", s.data_file != d.data_file}, {"frozen_type", s.frozen_type != d.frozen_type},
      {"checkpoint", s.checkpoint != d.checkpoint}};
  std::vector<std::string> unused;
  auto note = [&](const char* key, const std::string& why) {
    if (t.has(key) && changed.at(key)) unused.push_back(std::string("scene.") + key + " has no effect: " + why);
  };
  if (s.start != StartKind::loose) {
    const std::string why = s.start == StartKind::checkpoint ? "the particles and the box come from the checkpoint"
                                                             : "the particles and the box come from the data file";
    for (const char* key : {"length_x", "length_y", "flowing", "base", "base_thickness", "base_diameter",
                            "loose_packing_fraction", "seed"})
      note(key, why);
  } else {
    if (s.dimension == 3) note("base_diameter", "it sizes the 2D row base; the 3D base is an rcp-slice");
    if (s.dimension == 2) note("base_thickness", "it sizes the 3D rcp-slice; the 2D base is a row");
    if (s.dimension == 2) note("length_y", "a 2D cell has no y extent");
  }
  if (s.start != StartKind::data_file) note("data_file", "scene.start is not 'data-file'");
  if (s.start != StartKind::data_file) note("frozen_type", "scene.start is not 'data-file'");
  if (s.start != StartKind::checkpoint) note("checkpoint", "scene.start is not 'checkpoint'");
  return unused;
}

void read_contact(TableReader& t, ChuteConfig& c) {
  t.read("preset", c.contact_preset_name);
  try {
    c.contact = contact_preset(c.contact_preset_name);
  } catch (const std::invalid_argument& e) {
    t.fail("preset", e.what(), nullptr);
  }
  ContactModel& m = c.contact;
  const bool paper = m.parametrization == Parametrization::paper;
  t.read_choice("shape", m.shape, k_shapes);
  t.read("k_n", m.k_n, 0.0, 1e15, true);
  t.read("k_t", m.k_t, 0.0, 1e15);
  t.read("mu", m.mu, 0.0, 1e3);
  // Damping keys name the parametrisation's own quantity, so a number cannot be misread.
  t.read(paper ? "tau_n" : "gamma_n", m.damping_n, 0.0, 1e15);
  t.read(paper ? "tau_s" : "gamma_t", m.damping_t, 0.0, 1e15);
  const std::vector<std::string> others = paper ? std::vector<std::string>{"gamma_n", "gamma_t"}
                                                 : std::vector<std::string>{"tau_n", "tau_s"};
  for (const std::string& other : others)
    if (t.has(other))
      t.fail(other, std::string("belongs to the ") + (paper ? "LAMMPS" : "paper") + " parametrisation; preset '" +
                        c.contact_preset_name + "' uses " + (paper ? "tau_n, tau_s" : "gamma_n, gamma_t"),
             nullptr);
  try {
    m.validate();
  } catch (const std::invalid_argument& e) {
    t.fail("preset", std::string("gives an invalid model: ") + e.what(), nullptr);
  }
}

void read_run(TableReader& t, RunConfig& r) {
  t.read("tilt", r.tilt_degrees, 0.0, 90.0);
  if (r.tilt_degrees >= 90.0) t.fail("tilt", "must be below 90 degrees", nullptr);
  t.read("dt", r.dt, 0.0, 1.0, true);
  t.read_choice("integrator", r.integrator, k_integrators);
  t.read("allow_large_dt", r.allow_unstable_dt);
  t.read_choice("mode", r.mode, k_modes);
  t.read("steps", r.steps, 0, k_max_count);
  t.read("max_steps", r.max_steps, 1, k_max_count);
  t.read("window_steps", r.window_steps, 1, k_max_count);
  t.read("average_steps", r.average_steps, 0, k_max_count);
  t.read("max_speed", r.max_speed, 0.0, 1e6, true);
  t.read("threads", r.threads, 0, 4096);
  t.read("flow_frame", r.flow_frame);
  // The averaging starts at a sample after step run.steps - average_steps, and no sample is taken
  // at step 0: a fixed run must develop for at least one step before it averages.
  if (r.mode == RunMode::fixed && r.average_steps > 0 && r.average_steps >= r.steps)
    t.fail("average_steps",
           "(" + std::to_string(r.average_steps) + ") must be below run.steps (" + std::to_string(r.steps) +
               ") in a fixed run: averaging begins at a sample after the first step",
           nullptr);
}

void read_measure(TableReader& t, MeasureConfig& m) {
  t.read("slice_width", m.slice_width, 0.0, 1000.0, true);
  t.read("sample_every", m.sample_every, 1, k_max_count);
  t.read("blocks", m.blocks, 2, 10000);
  // The kernel's guard takes a fraction below 1 (an overlap of a whole contact diameter is no contact).
  t.read("overlap_guard", m.overlap_guard, 0.0, 1.0, true);
  if (m.overlap_guard >= 1.0) t.fail("overlap_guard", "must be below 1, got " + exact_text(m.overlap_guard), nullptr);
}

void read_output(TableReader& t, OutputConfig& o) {
  t.read("directory", o.directory);
  if (o.directory.empty()) t.fail("directory", "must not be empty", nullptr);
  t.read("checkpoint_every", o.checkpoint_every, 0, k_max_count);
  t.read("snapshot_every", o.snapshot_every, 0, k_max_count);
  std::vector<std::string> formats;
  if (t.has("snapshot_formats")) {
    t.read_strings("snapshot_formats", formats);
    o.snapshot_vtu = o.snapshot_dump = false;
    for (const std::string& f : formats) {
      if (f == "vtu") o.snapshot_vtu = true;
      else if (f == "dump") o.snapshot_dump = true;
      else t.fail("snapshot_formats", "has '" + f + "', not one of: vtu, dump", nullptr);
    }
  }
  t.read("progress_every", o.progress_every, 1, k_max_count);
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
                               const std::vector<std::string>& overrides) {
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
  TableReader scene(subtable(root, "scene", source_name), "scene", source_name);
  int dimension = 3;
  scene.read("dimension", dimension, 2, 3);
  ChuteConfig c = defaults_for(dimension);
  read_scene(scene, c.scene);
  scene.finish();
  c.warnings = unused_scene_keys(scene, c.scene, defaults_for(dimension).scene);
  if (root.empty()) c.warnings.push_back(source_name + " sets no key: the paper's " + std::to_string(dimension) + "D scene, every key at its default");
  TableReader contact(subtable(root, "contact", source_name), "contact", source_name);
  read_contact(contact, c);
  contact.finish();
  TableReader run(subtable(root, "run", source_name), "run", source_name);
  read_run(run, c.run);
  run.finish();
  TableReader measure(subtable(root, "measure", source_name), "measure", source_name);
  read_measure(measure, c.measure);
  measure.finish();
  TableReader output(subtable(root, "output", source_name), "output", source_name);
  read_output(output, c.output);
  output.finish();
  check_time_step(c, source_name);
  check_schedule(c, source_name);
  return c;
}

std::string to_toml(const ChuteConfig& c) {
  const SceneConfig& s = c.scene;
  const RunConfig& r = c.run;
  const MeasureConfig& m = c.measure;
  const OutputConfig& o = c.output;
  const bool paper = c.contact.parametrization == Parametrization::paper;
  auto quoted = [](const std::string& text) {
    std::ostringstream q;
    q << toml::value<std::string>(text);
    return q.str();
  };
  std::ostringstream t;
  t.precision(17);
  t << "[scene]\n"
    << "dimension = " << s.dimension << "\nlength_x = " << exact_text(s.length_x) << "\nlength_y = " << exact_text(s.length_y)
    << "\nflowing = " << s.flowing << "\nbase = \"" << name_of(s.base, k_bases) << "\"\nbase_thickness = "
    << exact_text(s.base_thickness) << "\nbase_diameter = " << exact_text(s.base_diameter)
    << "\nloose_packing_fraction = " << exact_text(s.loose_packing_fraction) << "\nseed = " << s.seed << "\nstart = \""
    << name_of(s.start, k_starts) << "\"\ndata_file = " << quoted(s.data_file) << "\nfrozen_type = " << s.frozen_type << "\ncheckpoint = " << quoted(s.checkpoint)
    << "\n\n[contact]\npreset = " << quoted(c.contact_preset_name) << "\nshape = \""
    << name_of(c.contact.shape, k_shapes) << "\"\nk_n = " << exact_text(c.contact.k_n) << "\nk_t = " << exact_text(c.contact.k_t)
    << "\nmu = " << exact_text(c.contact.mu) << '\n'
    << (paper ? "tau_n" : "gamma_n") << " = " << exact_text(c.contact.damping_n) << '\n'
    << (paper ? "tau_s" : "gamma_t") << " = " << exact_text(c.contact.damping_t) << "\n\n[run]\ntilt = "
    << exact_text(r.tilt_degrees) << "\ndt = " << exact_text(r.dt) << "\nintegrator = \"" << name_of(r.integrator, k_integrators)
    << "\"\nallow_large_dt = " << (r.allow_unstable_dt ? "true" : "false") << "\nmode = \"" << name_of(r.mode, k_modes)
    << "\"\nsteps = " << r.steps << "\nmax_steps = " << r.max_steps << "\nwindow_steps = " << r.window_steps
    << "\naverage_steps = " << r.average_steps << "\nmax_speed = " << exact_text(r.max_speed) << "\nthreads = " << r.threads
    << "\nflow_frame = " << (r.flow_frame ? "true" : "false") << "\n\n[measure]\nslice_width = "
    << exact_text(m.slice_width) << "\nsample_every = " << m.sample_every << "\nblocks = " << m.blocks
    << "\noverlap_guard = " << exact_text(m.overlap_guard) << "\n\n[output]\ndirectory = " << quoted(o.directory)
    << "\ncheckpoint_every = " << o.checkpoint_every << "\nsnapshot_every = " << o.snapshot_every
    << "\nsnapshot_formats = [" << (o.snapshot_vtu ? "\"vtu\"" : "")
    << (o.snapshot_vtu && o.snapshot_dump ? ", " : "") << (o.snapshot_dump ? "\"dump\"" : "")
    << "]\nprogress_every = " << o.progress_every << '\n';
  return t.str();
}

}  // namespace dem
