// dem_lammps_run: runs a LAMMPS data file (the chute benchmark's data.chute, or a scene written by
// `chute export --lammps-law`) with the parameters of shared/reference/lammps-chute/in.hooke or
// those given, through ContactModel{Parametrization::lammps}, so that bench/side_by_side.py can
// compare it with LAMMPS force for force and second for second.
//
//   in.hooke                                     here
//   pair_style gran/hooke/history 2e5 NULL 50 NULL 0.5 0   --law hooke --kn 2e5 (kt = 2/7 kn)
//                                                          --gamma-n 50 --gamma-t 0 --mu 0.5
//   (gran/hertz/history with the same numbers)              --law hertz
//   timestep 0.0001                               --dt 1e-4
//   fix gravity 1.0 chute 26.0                    --angle 26
//   neighbor 0.1 bin                              --skin 0.1
//   fix freeze on type 2                          --frozen-type 2
//   thermo 100                                    --thermo 100
//
// --dimension 2 reads a `dimension 2` data file (`chute export` of a 2D scene: disks in LAMMPS's
// x-y plane, ours in x-z; io/lammps_data.hpp maps the axes) and runs our 2D kernel; the gravity
// is then the chute's tilt in our x-z plane (LAMMPS's `fix gravity ... vector sin -cos 0`), and the
// dumps are written in LAMMPS's frame, so that they compare with its own.
//
// Output: thermo lines "step ke_trans ke_rot" (kinetic energies of the mobile particles; frozen
// ones are at rest), then the loop time and atom-steps/s counting every atom, frozen or not, as
// LAMMPS's "Loop time" and "Performance" lines do. Timing covers the stepping loop and the thermo
// sums, not the setup (reading, first neighbour build, first forces, dumps), as LAMMPS's loop time.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <map>
#include <string>
#include <type_traits>

#include "io/lammps_data.hpp"
#include "kernel/energy.hpp"
#include "kernel/primitives/thread_range.hpp"
#include "kernel/simulation.hpp"
#include "tools/chute/openmp_wait.hpp"
#include "tools/chute/thread_governor.hpp"

namespace {

// in.hooke's contact numbers, from the one place that defines them.
const dem::ContactModel k_in_hooke = dem::contact_preset("lammps-chute-hooke");

struct Options {
  std::string data;
  std::string law = "hooke";
  int dimension = 3;
  std::uint64_t steps = 1000;
  double k_n = k_in_hooke.k_n;
  double k_t = -1.0;  // < 0: 2/7 k_n, LAMMPS's NULL
  double gamma_n = k_in_hooke.damping_n;
  double gamma_t = k_in_hooke.damping_t;  // dampflag 0
  double mu = k_in_hooke.mu;
  double dt = 1e-4;
  double angle = 26.0;
  double skin = 0.1;
  bool flow_frame = false;
  bool even_split = false;
  int reorder_every = dem::NeighborSettings{}.reorder_every;
  dem::CellOrder cell_order = dem::NeighborSettings{}.cell_order;
  int frozen_type = 2;
  std::uint64_t thermo = 100;
  std::string dump_first, dump_last;
  double overlap_guard = 0.05;  // of the contact diameter; the chute driver's default
};

// The state went bad (an overlap above the guard, a NaN): exit 3, as the chute driver does.
struct BadState : std::runtime_error {
  using std::runtime_error::runtime_error;
};

template <int Dim>
void print_thermo(const dem::Simulation<Dim>& sim) {
  const dem::KineticEnergy e = dem::kinetic_energy(sim.particles());
  std::printf("%10llu %.15g %.15g\n", static_cast<unsigned long long>(sim.steps_done()), e.translational,
              e.rotational);
  std::fflush(stdout);
}

dem::LammpsData read_data(const Options& o, std::integral_constant<int, 3>) {
  return dem::read_lammps_data(o.data, o.frozen_type);
}
dem::LammpsPlaneData read_data(const Options& o, std::integral_constant<int, 2>) {
  return dem::read_lammps_data_2d(o.data, o.frozen_type);
}

template <int Dim>
int run(const Options& o) {
  auto data = read_data(o, std::integral_constant<int, Dim>{});
  if (data.frozen_with_velocity > 0)
    std::fprintf(stderr,
                 "warning: %zu frozen particles have non-zero velocities in %s; they are set to rest here, "
                 "while LAMMPS's fix freeze keeps them in the contact damping\n",
                 data.frozen_with_velocity, o.data.c_str());
  const std::size_t atoms = data.particles.size();

  dem::SimulationSettings s;
  s.contact.parametrization = dem::Parametrization::lammps;
  s.contact.shape = o.law == "hertz" ? dem::ForceShape::hertz : dem::ForceShape::linear;
  s.contact.k_n = o.k_n;
  s.contact.k_t = o.k_t < 0.0 ? 2.0 / 7.0 * o.k_n : o.k_t;
  s.contact.damping_n = o.gamma_n;
  s.contact.damping_t = o.gamma_t;
  s.contact.mu = o.mu;
  s.body_force = dem::BodyForce::chute(o.angle);
  s.dt = o.dt;
  s.neighbors.skin = o.skin;
  s.neighbors.flow_frame = o.flow_frame;
  s.neighbors.reorder_every = o.reorder_every;
  s.neighbors.cell_order = o.cell_order;
  // The guards check every thermo interval (they change no bit of the trajectory).
  s.guard.check_finite = true;
  s.guard.overlap_limit = o.overlap_guard;
  s.guard.check_every = o.thermo;

  char box[96];
  if constexpr (Dim == 3)
    std::snprintf(box, sizeof box, "%g x %g", data.box.length_x, data.box.length_y);
  else
    std::snprintf(box, sizeof box, "%g (2D, x-z plane)", data.box.length_x);
  std::printf("# dem_lammps_run: %s, %zu atoms (%zu frozen), box %s, %s, dt %g, angle %g, skin %g%s, "
              "%d threads\n",
              o.data.c_str(), atoms, data.frozen, box, s.contact.describe().c_str(), o.dt, o.angle, o.skin,
              o.flow_frame ? " (flow frame)" : "", dem::max_threads());

  const auto t_setup = std::chrono::steady_clock::now();
  dem::Simulation<Dim> sim(std::move(data.particles), data.box, s);
  sim.contacts().plan.balance_by_time = !o.even_split;
  try {
    sim.check_guards();  // the data file's own state: the guard would otherwise first look at step thermo
  } catch (const dem::SimulationFault& fault) {
    const dem::FaultReport& r = fault.report();
    if (r.kind != dem::FaultReport::Kind::overlap) throw BadState(std::string("the starting state of ") + o.data + ": " + fault.what());
    throw BadState("the starting state of " + o.data + " has an overlap of " + std::to_string(r.value) +
                   " of the contact diameter between atom ids " + std::to_string(r.first.value) + " and " +
                   std::to_string(r.second.value) + ", above --overlap-guard " + std::to_string(o.overlap_guard));
  }
  const double setup_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_setup).count();
  if (!o.dump_first.empty()) dem::write_lammps_dump(o.dump_first, sim.particles(), sim.box(), sim.steps_done());

  std::printf("#       step ke_trans ke_rot\n");
  print_thermo(sim);
  const auto t_loop = std::chrono::steady_clock::now();
  dem::ThreadGovernor governor(dem::max_threads(), "dem_lammps_run");
  while (sim.steps_done() < o.steps) {
    governor.between_batches();
    const std::uint64_t left = o.steps - sim.steps_done();
    const std::uint64_t to_thermo = o.thermo - sim.steps_done() % o.thermo;
    try {
      sim.run(std::min(left, to_thermo));
    } catch (const dem::SimulationFault& fault) {
      throw BadState(fault.what());
    }
    if (sim.steps_done() % o.thermo == 0 || sim.steps_done() == o.steps) print_thermo(sim);
  }
  const double loop_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_loop).count();
  if (!o.dump_last.empty()) dem::write_lammps_dump(o.dump_last, sim.particles(), sim.box(), sim.steps_done());

  const auto& nb = sim.neighbors();
  std::printf("Setup time: %.6f s\n", setup_seconds);
  std::printf("Loop time: %.6f s for %llu steps with %zu atoms on %d threads\n", loop_seconds,
              static_cast<unsigned long long>(o.steps), atoms, dem::max_threads());
  std::printf("Performance: %.6g atom-steps/s\n",
              loop_seconds > 0.0 ? static_cast<double>(atoms) * static_cast<double>(o.steps) / loop_seconds : 0.0);
  std::printf("Neighbor builds: %zu, reorders: %zu, lost history: %zu, pairs: %zu, touching: %zu, memory: %.1f MB\n",
              nb.builds(), nb.reorders(), nb.lost_history(), sim.contacts().size(), sim.contacts().touching_count(),
              static_cast<double>(sim.bytes()) / 1e6);
  const auto mem = sim.memory();
  const double per = 1.0 / static_cast<double>(sim.particles().size());
  std::printf("Bytes per particle: %.0f (particles %.0f, pair table %.0f, cell grid and neighbour state %.0f, deferred shares %.0f)\n",
              static_cast<double>(mem.total()) * per, static_cast<double>(mem.particles) * per,
              static_cast<double>(mem.contacts) * per, static_cast<double>(mem.neighbors) * per,
              static_cast<double>(mem.deferred_shares) * per);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  dem::bound_openmp_spinning(argv);
  Options o;
  CLI::App app{"Run a LAMMPS data file with the parameters of in.hooke (LAMMPS parametrisation)"};
  app.add_option("--data", o.data, "LAMMPS data file (atom_style sphere)")->required();
  app.add_option("--dimension", o.dimension, "3: spheres (default); 2: a dimension 2 data file, disks")
      ->check(CLI::IsMember({2, 3}));
  app.add_option("--law", o.law, "contact law: hooke (gran/hooke/history) or hertz (gran/hertz/history)")
      ->check(CLI::IsMember({"hooke", "hertz"}));
  app.add_option("--steps", o.steps, "number of steps");
  app.add_option("--kn", o.k_n, "normal stiffness k_n");
  app.add_option("--kt", o.k_t, "tangential stiffness k_t (default 2/7 k_n)");
  app.add_option("--gamma-n", o.gamma_n, "normal damping gamma_n (times m_eff)");
  app.add_option("--gamma-t", o.gamma_t, "tangential damping gamma_t (0: dampflag 0)");
  app.add_option("--mu", o.mu, "friction coefficient");
  app.add_option("--dt", o.dt, "time step");
  app.add_option("--angle", o.angle, "chute angle in degrees");
  app.add_option("--skin", o.skin, "neighbour skin");
  app.add_flag("--flow-frame", o.flow_frame,
               "rebuild test in the frame of the mean flow u(z) (same physics, rarer neighbour builds)");
  app.add_flag("--even-split", o.even_split,
               "cut the pairs into chunks of equal estimated cost instead of by the threads' measured speed "
               "(the same results either way)");
  app.add_option("--reorder-every", o.reorder_every, "reorder slots along the cell order every this many neighbour builds (0: never)")
      ->check(CLI::NonNegativeNumber);
  const std::map<std::string, dem::CellOrder> orders(dem::cell_order_names().begin(), dem::cell_order_names().end());
  app.add_option("--cell-order", o.cell_order, "slot order of the cells (kernel/cell_grid.hpp; default automatic)")
      ->transform(CLI::CheckedTransformer(orders));
  app.add_option("--frozen-type", o.frozen_type, "atom type of the frozen base (0: none)");
  app.add_option("--thermo", o.thermo, "thermo output every this many steps")->check(CLI::PositiveNumber);
  app.add_option("--dump-first", o.dump_first, "dump custom file of the state and forces after setup (step 0)");
  app.add_option("--dump-last", o.dump_last, "dump custom file of the state and forces after the last step");
  app.add_option("--overlap-guard", o.overlap_guard,
                 "stop (exit 3) when an overlap exceeds this fraction of the contact diameter (0: off)")
      ->check(CLI::Range(0.0, 0.999999));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  try {
    return o.dimension == 3 ? run<3>(o) : run<2>(o);
  } catch (const BadState& e) {
    std::fprintf(stderr, "dem_lammps_run: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dem_lammps_run: %s\n", e.what());
    return 1;
  }
}
