// The chute command: runs a configured chute flow, resumes one from its checkpoint, or exports a
// scene to LAMMPS.
//   chute run [config.toml] [--set table.key=value]...      (no file: the paper's 3D Hertz scene)
//   chute resume run-dir/checkpoint.bin [--set run.steps=N]...
//   chute export (config.toml | checkpoint.bin) --to dir [--steps N] [--lammps-law]
//   chute config [config.toml] [--set ...]                  (prints the full configuration)
// Exit status: 0 finished (whatever the flow did), 1 bad input (the command line included) or an
// I/O error, 3 the state went bad (NaN, overlap, a particle out of the chute), 130 interrupted (a
// checkpoint was written; interrupted during setup, before the run began, nothing was).
#include <CLI/CLI.hpp>

#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tools/chute/checkpoint.hpp"
#include "tools/chute/chute_run.hpp"
#include "tools/chute/chute_scenes.hpp"
#include "tools/chute/lammps_export.hpp"
#include "tools/chute/openmp_wait.hpp"
#include "tools/chute/stacked_layer.hpp"

#include "dem_git_info.hpp"  // DEM_GIT_COMMIT, DEM_GIT_DIRTY: written by the build (tools/CMakeLists.txt)
#ifndef DEM_VERSION
#define DEM_VERSION "unknown"
#endif
#ifndef DEM_BUILD_FLAGS
#define DEM_BUILD_FLAGS "unknown"
#endif

namespace {

using namespace dem;

std::atomic<bool> g_stop{false};

// While the run goes on, a signal asks for a checkpoint at the next sample.
extern "C" void request_stop(int) { g_stop.store(true); }

// While the scene is built or read (seconds to minutes for millions of particles) there is nothing
// to save: a signal ends the program at once, saying so (write(2) and _exit are async-signal-safe).
extern "C" void stop_during_setup(int signal) {
  constexpr char k_message[] = "\nchute: interrupted during setup, before the run began; nothing to resume from\n";
  [[maybe_unused]] const ssize_t written = ::write(STDERR_FILENO, k_message, sizeof k_message - 1);
  (void)signal;
  ::_exit(130);
}

constexpr int k_stop_signals[] = {SIGINT, SIGTERM, SIGHUP};

void on_stop_signals(void (*handler)(int)) {
  for (const int s : k_stop_signals) std::signal(s, handler);
}

// A step count on the command line: a whole number above 0 that fits LAMMPS's step counter (a
// signed 64-bit integer), so that no count is clamped on its way into an input file.
const CLI::Validator k_positive_steps(
    [](std::string& text) {
      const bool whole = !text.empty() && text.find_first_not_of("0123456789") == std::string::npos;
      const std::string digits = whole ? text.substr(std::min(text.find_first_not_of('0'), text.size())) : "";
      const std::string k_largest = "9223372036854775807";
      const bool fits = digits.size() < k_largest.size() || (digits.size() == k_largest.size() && digits <= k_largest);
      return whole && !digits.empty() && fits ? std::string()
                                              : "must be a whole number of steps from 1 to " + k_largest + ", got '" + text + "'";
    },
    "STEPS > 0");

// A run directory given to resume stands for its checkpoint.
const CLI::Validator k_run_directory_checkpoint(
    [](std::string& path) {
      std::error_code unreadable;  // then the path is left as given, for the existence check to name
      if (std::filesystem::is_directory(path, unreadable))
        path = (std::filesystem::path(path) / "checkpoint.bin").string();
      return std::string();
    },
    "");

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("cannot read config file " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The config of a file (or, with no file, the defaults), its warnings printed.
ChuteConfig load_config(const std::string& path, const std::vector<std::string>& overrides) {
  // Errors name where the value came from: the file, or the --set values (no file: only those).
  const std::string source = path.empty() ? "--set" : overrides.empty() ? path : path + " or --set";
  ChuteConfig c = parse_chute_config(path.empty() ? "" : read_text(path), source, overrides);
  if (path.empty() && overrides.empty()) c.warnings.clear();  // no file: the defaults, as documented
  for (const std::string& w : c.warnings) std::fprintf(stderr, "chute: warning: %s\n", w.c_str());
  return c;
}

template <int Dim>
void print_summary(const ChuteRun<Dim>& run, const RunSummary& s) {
  std::printf("%s\n%s\noutputs in %s\n", s.verdict.c_str(), summary_line(s, Dim, max_threads()).c_str(),
              run.config().output.directory.c_str());
}

template <int Dim>
int execute(std::unique_ptr<ChuteRun<Dim>> run, std::uint64_t stop_after) {
  std::printf("chute: %s; %s; tilt %g deg, dt %g, %d thread%s\n", run->scene_description().c_str(),
              run->config().contact.describe().c_str(), run->config().run.tilt_degrees, run->config().run.dt,
              max_threads(), max_threads() == 1 ? "" : "s");
  std::fflush(stdout);  // before the run's notices on stderr, also when stdout is a pipe
  on_stop_signals(request_stop);
  const RunSummary s = run->run(g_stop, stop_after);
  if (s.interrupted) {
    std::printf("interrupted at step %llu; resume with: chute resume %s/checkpoint.bin\n",
                static_cast<unsigned long long>(s.steps), run->config().output.directory.c_str());
    return 130;
  }
  print_summary(*run, s);
  return 0;
}

// The one place where the dimension (from a config or a checkpoint's header) becomes a type.
template <class F>
int with_dimension(int dimension, F&& f) {
  return dimension == 3 ? f.template operator()<3>() : f.template operator()<2>();
}

template <int Dim>
void export_state(const ParticleColumns<Dim>& p, const PeriodicBox& box, const ChuteConfig& c, const std::string& to,
                  std::uint64_t steps, bool lammps_law) {
  LammpsExportOptions options;
  options.steps = steps;
  const ContactModel model = lammps_law ? lammps_parametrised_model(c.contact, p) : c.contact;
  if (lammps_law) std::printf("contact law: %s (the LAMMPS-parametrised law of %s)\n", model.describe().c_str(),
                              c.contact.describe().c_str());
  const LammpsExportSummary s =
      export_lammps_scene<Dim>(to, p, box, model, c.run.tilt_degrees, c.run.dt, options);
  std::printf("wrote %s and %s (%zu atoms, %zu frozen)\n", s.data_file.string().c_str(), s.input_file.string().c_str(),
              s.atoms, s.frozen);
  for (const std::string& note : s.mapping.inexact) std::printf("note: %s\n", note.c_str());
  std::printf("run it with: mpirun --allow-run-as-root -np 2 lmp -in %s\n", s.input_file.string().c_str());
}

}  // namespace

int main(int argc, char** argv) {
  bound_openmp_spinning(argv);
  on_stop_signals(stop_during_setup);
  CLI::App app{"chute: gravity-driven dense granular chute flow (DEM)"};
  app.set_version_flag("--version", std::string("chute (dem_chute) ") + DEM_VERSION + ", commit " + DEM_GIT_COMMIT +
                                        (DEM_GIT_DIRTY ? " with changes to tracked files" : "") + "\nbuild: " +
                                        DEM_BUILD_FLAGS);
  app.require_subcommand(1);
  std::vector<std::string> overrides;
  std::string config_path, checkpoint_path, export_source, export_to;
  std::uint64_t stop_after = 0, export_steps = 1000;
  bool export_lammps_law = false;

  CLI::App* run_cmd = app.add_subcommand("run", "run a chute configured by a TOML file (docs/chute.md)");
  run_cmd->add_option("config", config_path, "TOML config (default: the paper's 3D Hertz scene)")->check(CLI::ExistingFile);
  run_cmd->add_option("--set", overrides, "override a config key: table.key=value (repeatable)");
  run_cmd->add_option("--stop-after", stop_after,
                      "stop at the first sample at or after this step, as if interrupted (for tests)")
      ->check(k_positive_steps);

  CLI::App* resume_cmd = app.add_subcommand("resume", "continue a run from its checkpoint");
  resume_cmd->add_option("checkpoint", checkpoint_path, "the run's checkpoint.bin (or its run directory)")
      ->required()
      ->transform(k_run_directory_checkpoint)
      ->check(CLI::ExistingFile);
  resume_cmd->add_option("--set", overrides,
                         "override one of " + resumable_keys() + "; any other key only with its stored value (repeatable)");
  resume_cmd->add_option("--stop-after", stop_after,
                         "stop at the first sample at or after this step, as if interrupted (for tests)")
      ->check(k_positive_steps);

  CLI::App* export_cmd = app.add_subcommand("export", "write a scene (config or checkpoint) as LAMMPS data + input");
  export_cmd->add_option("source", export_source, "a TOML config or a checkpoint")->required()->check(CLI::ExistingFile);
  export_cmd->add_option("--to", export_to, "directory for data.scene and in.scene")->required();
  export_cmd->add_option("--steps", export_steps, "steps the LAMMPS input runs")->check(k_positive_steps);
  export_cmd->add_option("--set", overrides, "override a config key (config sources only)");
  export_cmd->add_flag("--lammps-law", export_lammps_law,
                       "export the LAMMPS-parametrised law of the scene's law (base held by fix freeze), which "
                       "dem_lammps_run runs force for force (docs/lammps_export.md)");

  CLI::App* config_cmd = app.add_subcommand("config", "print the full configuration a run would use");
  config_cmd->add_option("config", config_path, "TOML config")->check(CLI::ExistingFile);
  config_cmd->add_option("--set", overrides, "override a config key: table.key=value (repeatable)");

  // A first word that is no command is named (CLI11 would only say that a command is required).
  if (argc > 1 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      names += (names.empty() ? "" : ", ") + sub->get_name();
      known = known || sub->get_name() == argv[1];
    }
    if (!known) {
      std::fprintf(stderr, "chute: '%s' is not a command (%s; chute --help says more)\n", argv[1], names.c_str());
      return 1;
    }
  }
  // A command line CLI11 refuses is bad input: exit 1, as documented (CLI11's own codes are 100+).
  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 1;
  }
  try {
    if (*config_cmd) {
      std::printf("%s", to_toml(load_config(config_path, overrides)).c_str());
      return 0;
    }
    if (*run_cmd) {
      const ChuteConfig c = load_config(config_path, overrides);
      return with_dimension(c.scene.dimension, [&]<int Dim>() { return execute(ChuteRun<Dim>::start(c), stop_after); });
    }
    if (*resume_cmd)
      return with_dimension(checkpoint_dimension(checkpoint_path), [&]<int Dim>() {
        return execute(ChuteRun<Dim>::resume(checkpoint_path, overrides, stop_after), stop_after);
      });
    // export: a config (its initial scene) or a checkpoint (its running state), told apart by the
    // checkpoint's magic bytes, not by the file's name.
    const bool from_checkpoint = looks_like_checkpoint(export_source);
    if (from_checkpoint && !overrides.empty()) throw std::invalid_argument("export: --set applies to config sources only");
    ChuteConfig c;  // a checkpoint source carries its own
    if (!from_checkpoint) c = load_config(export_source, overrides);
    return with_dimension(from_checkpoint ? checkpoint_dimension(export_source) : c.scene.dimension, [&]<int Dim>() {
      if (from_checkpoint) {
        const auto saved = read_checkpoint<Dim>(export_source);
        export_state(saved.particles, saved.box, parse_chute_config(saved.config_toml, export_source), export_to,
                     export_steps, export_lammps_law);
      } else if (c.scene.start == StartKind::checkpoint) {
        // A config that starts from another run's state exports that state, with the config's law.
        const auto saved = read_starting_state<Dim>(c.scene);
        export_state(saved.particles, saved.box, c, export_to, export_steps, export_lammps_law);
      } else {
        check_scene_memory(c.scene);
        const ChuteScene<Dim> scene = make_chute_scene<Dim>(c.scene);
        export_state(scene.particles, scene.box, c, export_to, export_steps, export_lammps_law);
      }
      return 0;
    });
  } catch (const RunStateError& e) {
    std::fprintf(stderr, "\nchute: %s\n", e.what());
    return 3;
  } catch (const RunOutOfMemory& e) {
    std::fprintf(stderr, "\nchute: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "chute: %s\n", e.what());
    return 1;
  }
}
