// The chute driver's configuration: what a TOML file (and the command line's --set key=value)
// can say, with the defaults of the paper's 3D scene. Each key is declared once, in
// chute_config.cpp's table of keys (its member, its range, whether a resume may change it); the
// reader, to_toml and the resume check come from that table, and a test checks docs/chute.md
// against it. parse_chute_config() rejects unknown keys, wrong types and out-of-range values by name.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "kernel/models/contact_model.hpp"
#include "kernel/simulation.hpp"

namespace dem {

enum class BaseKind {
  rcp_slice,  // 3D: a slab cut from a random close packing of identical spheres, frozen
  row,        // 2D: a regular row of disks (of diameter base_diameter) touching each other
};

enum class StartKind {
  loose,      // mobile particles placed at random, without overlap, above the base
  data_file,  // a LAMMPS data file (atom_style sphere), one type frozen
  checkpoint, // another run's checkpoint: its particles, velocities and contact history, as a new run
};

struct SceneConfig {
  int dimension = 3;
  double length_x = 18.6, length_y = 9.3;  // periodic box, units of d (length_y unused in 2D)
  std::size_t flowing = 8000;              // mobile particles (loose start)
  BaseKind base = BaseKind::rcp_slice;
  double base_thickness = 1.5;             // rcp_slice: height of the slab cut from the packing, in d
  double base_diameter = 2.0;              // row: disk diameter of the base row, in d
  double loose_packing_fraction = 0.3;     // loose start: packing fraction of the random placement
  std::uint64_t seed = 1;
  StartKind start = StartKind::loose;
  std::string data_file;                   // start = data_file
  int frozen_type = 2;                     // start = data_file: the atom type that is the base
  std::string checkpoint;                  // start = checkpoint: the checkpoint file
  int stack = 1;                           // start = checkpoint: copies of its mobile layer, stacked (stacked_layer.hpp)
  double perturb = 0.0;                    // start = checkpoint: rms velocity kick per axis, from seed (velocity_kick.hpp)
};

enum class RunMode {
  fixed,   // run exactly `steps` steps, averaging over the last `average_steps` of them
  steady,  // run until the steady-state detector says so (at most max_steps), then average
};

struct RunConfig {
  double tilt_degrees = 24.0;
  double dt = 1e-4;
  Integrator integrator = Integrator::velocity_verlet;  // the kernel's own choice
  bool allow_unstable_dt = false;
  RunMode mode = RunMode::fixed;
  std::uint64_t steps = 200000;           // fixed: total steps
  std::uint64_t max_steps = 20000000;     // steady: give up the search for a steady state after this many
  std::uint64_t window_steps = 200000;    // steady: detector window length
  std::uint64_t average_steps = 100000;   // the averaging window after the transient (or at the end)
  double max_speed = 50.0;                // steady: rms speed (sqrt(g d)) above which rising energy means "accelerating"
  int threads = 0;                        // 0: OpenMP's default
  bool flow_frame = false;                // neighbour rebuild test in the mean flow's frame (kernel/primitives/flow_profile.hpp)
  CellOrder cell_order = CellOrder::automatic;  // slot order of the cells (kernel/cell_grid.hpp)
};

struct MeasureConfig {
  double slice_width = 0.5;               // z slices, units of d
  std::uint64_t sample_every = 100;       // steps between samples of profiles and time series
  std::size_t blocks = 10;                // block averages for standard errors
  double overlap_guard = 0.05;            // warn when an overlap exceeds this fraction of d
};

struct OutputConfig {
  std::string directory = "chute-run";
  std::uint64_t checkpoint_every = 100000;   // 0: only at the end (and on SIGINT/SIGTERM)
  std::uint64_t snapshot_every = 0;          // 0: no snapshots
  bool snapshot_vtu = true;
  bool snapshot_dump = true;
  std::uint64_t progress_every = 10000;      // plain progress lines (when stdout is not a terminal)
};

struct ChuteConfig {
  SceneConfig scene;
  std::string contact_preset_name = "3d-hertz";
  ContactModel contact = contact_preset("3d-hertz");  // the preset, then any [contact] keys over it
  RunConfig run;
  MeasureConfig measure;
  OutputConfig output;
  // What the reader noticed but did not refuse (keys that have no effect, a file that sets no key);
  // not part of the configuration, never written back.
  std::vector<std::string> warnings;
};

// What a config is read for. A resume leaves the fixed run's averaging window to the resumed run,
// which checks it against the step it is at and names run.steps (a resume cannot change
// run.average_steps).
enum class ConfigUse { start, resume };

// Reads TOML text (then `overrides`, each "table.key=value" in TOML syntax) into a validated config.
// Throws std::invalid_argument naming the file, the key and what is wrong.
ChuteConfig parse_chute_config(const std::string& toml_text, const std::string& source_name,
                               const std::vector<std::string>& overrides = {}, ConfigUse use = ConfigUse::start);

// The config as TOML, every key written: stored in checkpoints and run metadata, and read back by
// parse_chute_config to the same values.
std::string to_toml(const ChuteConfig& config);

// A config key as declared: [table] and name, and whether a resumed run may change it (how long
// it runs, where it writes; never the physics).
struct ConfigKeyName {
  std::string table, name;
  bool resumable = false;
  std::string dotted() const { return table + "." + name; }
};

// Every declared key, in the order a config is read and written. The damping keys of both
// parametrisations are listed (tau_n, tau_s for the paper's; gamma_n, gamma_t for LAMMPS's), though
// a config holds one pair.
std::vector<ConfigKeyName> config_keys();

// Throws std::invalid_argument for an override ("table.key=value") of a declared key that a
// resumed run may not change, given a value other than the stored config's (numbers compared by
// value), naming both values and the keys it may change. Checked before the overrides are read
// into the config, so that a change is named as such rather than by what it breaks.
void check_resume_overrides(const ChuteConfig& stored, const std::vector<std::string>& overrides);
// The keys a resume may change, as "run.steps, run.max_steps, ...": what --help and the refusal
// above name.
std::string resumable_keys();

}  // namespace dem
