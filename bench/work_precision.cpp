// Accuracy against cost for velocity Verlet and Gear (issue 5): writes one CSV that
// bench/work_precision.py turns into the plot and table of docs/accuracy.md. Units: d = m = g = 1.
//
//   cost       seconds of wall time per simulated time unit per particle, measured on a dense
//              packing (3D: 16 000 spheres; 2D: 8 000 disks) with the same law, integrator and
//              dt; the two-particle scenes below are far too small to time.
//   collision  (a) head-on, v = 1: e_n and contact time against the exact linear solution or an
//              RK4 reference (Hertz), averaged over 64 impact phases; and the worst of 64 single
//              phases at the nominal dt;
//   oblique    (b) v_n = 1, v_t = 0.5 and 2 (3D), 32 phases: tangential restitution, spin and
//              e_n against Gear at dt_min / 16;
//   packing    (c) a settled dense packing under chute gravity, 0.05 time units: the largest and
//              the RMS position error against Gear at dt_min / 16; and the chaos horizon, the
//              time over which a 1e-12 d displacement of every particle grows to 1e-3 d;
//   precision  what single precision would give and cost (see the end of the file).
// Nominal dt: 2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5; the collision scenes take dt = t_c / round(t_c /
// dt_nominal), so that a contact spans whole steps (see tests/unit/test_integrators.cpp).
//
// (d) The steady chute (flow rate and packing fraction against a small-dt run) needs the chute
// driver; see docs/accuracy.md for the hook.
//
//   build/bench/work_precision [--quick] [--csv FILE]

// Single precision: the contact laws are written over a number type R, and R = float works but
// for one line: soa/vec3.hpp's select() has only a double overload, so select(bool, float, float)
// narrows through double (exactly, but with a warning). The overload below must precede the
// project headers so that the template in vec3.hpp finds it.
namespace dem {
constexpr float select(bool m, float a, float b) { return m ? a : b; }
}  // namespace dem

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "kernel/simulation.hpp"
#include "scenes/accuracy_scenes.hpp"
#include "scenes/packings.hpp"

namespace {

using namespace dem;
using namespace dem::scenes;

struct Row {
  std::string scene, law;
  int dim;
  std::string integrator;
  double dt;
  std::string metric;
  double value, reference, error, cost;
};

std::vector<Row> g_rows;

void emit(const Row& r) {
  g_rows.push_back(r);
  std::printf("%-9s %-10s %dD %-6s dt %-9.4g %-18s %.10g (ref %.10g) error %.3e cost %.3e\n", r.scene.c_str(),
              r.law.c_str(), r.dim, r.integrator.c_str(), r.dt, r.metric.c_str(), r.value, r.reference, r.error,
              r.cost);
  std::fflush(stdout);
}

const char* name_of(Integrator integrator) { return integrator == Integrator::gear3 ? "gear3" : "verlet"; }
int dim_of(const std::string& law) { return law == "2d-linear" ? 2 : 3; }

std::vector<double> g_nominal_dt = {2e-4, 1e-4, 5e-5, 2.5e-5, 1.25e-5};
const Integrator k_integrators[] = {Integrator::velocity_verlet, Integrator::gear3};
const char* const k_laws[] = {"2d-linear", "3d-linear", "3d-hertz"};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// --- cost -------------------------------------------------------------------------------------
// Every integrator and dt of one law is timed in turns (7 rounds of 200 steps after 20 untimed
// ones, the fastest kept), so that a change in the machine's load hits all alike.
std::map<std::string, double> g_cost;  // law | integrator | dt (nominal) -> cost
std::string cost_key(const std::string& law, Integrator integrator, double dt_nominal) {
  return law + "|" + name_of(integrator) + "|" + std::to_string(dt_nominal);
}

// The timed scene: a close-packed crystal at a neighbour distance of just over d with every site
// jittered by up to 0.004 d (3D: FCC, 20 x 10 x 20 cells, 16 000 spheres; 2D: triangular,
// 100 x 80 disks), periodic in x (and y), the bottom layer frozen, random velocities and spins
// of up to 0.01 (a particle moves less than its jitter in a timed run), under chute gravity: about 2 touching contacts per sphere (1.5 per particle on
// data.chute) and 1.5 per disk, steady, with rare rebuilds, as in the dense bulk of a chute; the
// same work per step whatever the dt.
template <int Dim>
ParticleColumns<Dim> cost_start(PeriodicBox& box) {
  constexpr double k_spacing = Dim == 3 ? 1.001 : 1.0;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-0.01, 0.01), jitter(-0.004, 0.004);
  ParticleColumns<Dim> p;
  std::uint32_t next = 0;
  auto place = [&](double x, double y, double z, bool bottom) {
    const ParticleIndex i =
        p.add(ParticleId{next++}, x + jitter(rng), Dim == 3 ? y + jitter(rng) : 0.0, z + jitter(rng), 1.0, 1.0);
    p.vel_x[i] = u(rng);
    p.vel_z[i] = u(rng);
    p.omega_y[i] = u(rng);
    if constexpr (Dim == 3) {
      p.vel_y[i] = u(rng);
      p.omega_x[i] = u(rng);
      p.omega_z[i] = u(rng);
    }
    if (bottom) p.freeze(i);
  };
  if constexpr (Dim == 3) {
    const int nx = 20, ny = 10, nz = 20;
    const double a = k_spacing * std::sqrt(2.0);
    constexpr double basis[4][3] = {{0.0, 0.0, 0.0}, {0.5, 0.5, 0.0}, {0.5, 0.0, 0.5}, {0.0, 0.5, 0.5}};
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i)
          for (const auto& b : basis)
            place((i + b[0] + 0.25) * a, (j + b[1] + 0.25) * a, (k + b[2] + 0.5) * a, k == 0 && b[2] == 0.0);
    box = PeriodicBox(nx * a, ny * a);
  } else {
    const int nx = 100, rows = 80;
    const double row = k_spacing * std::sqrt(3.0) / 2.0;
    for (int r = 0; r < rows; ++r)
      for (int i = 0; i < nx; ++i) place((i + 0.25 + 0.5 * (r % 2)) * k_spacing, 0.0, 0.5 + r * row, r == 0);
    box = PeriodicBox(nx * k_spacing, 1.0);
  }
  return p;
}

template <int Dim>
void measure_costs(const std::string& law, bool quick) {
  const ContactModel model = contact_preset(law);
  PeriodicBox box;
  ParticleColumns<Dim> start = cost_start<Dim>(box);
  {  // settle under gravity first: the crystal's gaps close within 0.05 time units
    SimulationSettings s = settings_for(model, 1e-4, Integrator::velocity_verlet);
    s.body_force = BodyForce::chute(24.0);
    Simulation<Dim> settle(start, box, s);
    settle.run(quick ? 500 : 3000);
    start = settle.particles();
  }
  struct Timed {
    Integrator integrator;
    double dt;
    double best = 1e300, contacts = 0.0;
  };
  std::vector<Timed> runs;
  for (double dt : g_nominal_dt)
    for (Integrator integrator : k_integrators) runs.push_back({integrator, dt});
  // Every round starts each run afresh from the same state, so all see the same contacts.
  const int steps = quick ? 60 : 200, rounds = quick ? 1 : 7;
  for (int round = 0; round < rounds; ++round)
    for (Timed& r : runs) {
      SimulationSettings s = settings_for(model, r.dt, r.integrator);
      s.body_force = BodyForce::chute(24.0);
      Simulation<Dim> sim(start, box, s);
      sim.run(20);
      const auto t0 = std::chrono::steady_clock::now();
      sim.run(static_cast<std::uint64_t>(steps));
      r.best = std::min(r.best, seconds_since(t0));
      r.contacts = static_cast<double>(sim.contacts().touching_count()) / static_cast<double>(start.size());
    }
  for (const Timed& r : runs) {
    const double cost = r.best / steps / static_cast<double>(start.size()) / r.dt;
    g_cost[cost_key(law, r.integrator, r.dt)] = cost;
    emit({"cost", law, Dim, name_of(r.integrator), r.dt, "contacts_per_particle", r.contacts, 0.0, 0.0, cost});
    emit({"cost", law, Dim, name_of(r.integrator), r.dt, "s_per_time_per_particle", cost, 0.0, 0.0, cost});
  }
}

void run_cost(bool quick) {
  for (const char* law : k_laws) {
    if (dim_of(law) == 2)
      measure_costs<2>(law, quick);
    else
      measure_costs<3>(law, quick);
  }
}

// --- (a) head-on --------------------------------------------------------------------------------
template <int Dim>
void head_on(const std::string& law, int phases) {
  const ContactModel model = contact_preset(law);
  const ContactOutcome ref = model.shape == ForceShape::linear
                                 ? linear_contact_exact(model.k_n, model.damping_n, 0.5)
                                 : contact_reference(model.shape, model.k_n, model.damping_n, 0.5, 1.0, 1e-8);
  for (Integrator integrator : k_integrators)
    for (double nominal : g_nominal_dt) {
      const double dt = ref.contact_time / std::round(ref.contact_time / nominal);
      const SimulationSettings s = settings_for(model, dt, integrator);
      const CollisionRun mean = collide_phase_averaged<Dim>(s, 1.0, phases);
      // The worst single phase at the nominal dt: what one collision in a flow may be off by.
      double worst = 0.0;
      for (int k = 0; k < phases; ++k)
        worst = std::max(worst, std::fabs(collide<Dim>(settings_for(model, nominal, integrator), 1.0, (k + 0.5) / phases)
                                              .restitution -
                                          ref.restitution));
      const double cost = g_cost[cost_key(law, integrator, nominal)];
      emit({"collision", law, Dim, name_of(integrator), dt, "e_n", mean.restitution, ref.restitution,
            std::fabs(mean.restitution - ref.restitution), cost});
      emit({"collision", law, Dim, name_of(integrator), nominal, "e_n_worst_phase", ref.restitution + worst,
            ref.restitution, worst, cost});
      emit({"collision", law, Dim, name_of(integrator), dt, "t_c_relative", mean.contact_time, ref.contact_time,
            std::fabs(mean.contact_time - ref.contact_time) / ref.contact_time, cost});
    }
}

// --- (b) oblique --------------------------------------------------------------------------------
void oblique(const std::string& law, double tangential, int phases) {
  const ContactModel model = contact_preset(law);
  const ContactOutcome normal = model.shape == ForceShape::linear
                                    ? linear_contact_exact(model.k_n, model.damping_n, 0.5)
                                    : contact_reference(model.shape, model.k_n, model.damping_n, 0.5, 1.0, 1e-8);
  const double t_c = normal.contact_time;
  const double finest = t_c / std::round(t_c / g_nominal_dt.back());
  const CollisionRun ref =
      collide_phase_averaged<3>(settings_for(model, finest / 16, Integrator::gear3), 1.0, phases, tangential);
  const std::string scene = "oblique_vt" + std::string(tangential < 1.0 ? "0.5" : "2");
  for (Integrator integrator : k_integrators)
    for (double nominal : g_nominal_dt) {
      const double dt = t_c / std::round(t_c / nominal);
      const CollisionRun o = collide_phase_averaged<3>(settings_for(model, dt, integrator), 1.0, phases, tangential);
      const double cost = g_cost[cost_key(law, integrator, nominal)];
      emit({scene, law, 3, name_of(integrator), dt, "tangential_restitution", o.tangential, ref.tangential,
            std::fabs(o.tangential - ref.tangential), cost});
      emit({scene, law, 3, name_of(integrator), dt, "spin", o.spin, ref.spin, std::fabs(o.spin - ref.spin), cost});
      emit({scene, law, 3, name_of(integrator), dt, "e_n", o.restitution, ref.restitution,
            std::fabs(o.restitution - ref.restitution), cost});
    }
}

// --- (c) dense packing ----------------------------------------------------------------------------
template <int Dim>
struct Packing {
  ParticleColumns<Dim> particles;
  PeriodicBox box;
};

template <int Dim>
Packing<Dim> settled_packing(const ContactModel& model) {
  const int nx = 8, ny = Dim == 3 ? 6 : 1, nz = Dim == 3 ? 8 : 24;
  SimulationSettings s = settings_for(model, 5e-5, Integrator::velocity_verlet);
  s.body_force = BodyForce::chute(24.0);
  Simulation<Dim> sim(jittered_lattice<Dim>(nx, ny, nz, 0.97, 0.05, true, 7), PeriodicBox(nx * 0.97, ny * 0.97), s);
  sim.run(static_cast<std::uint64_t>(0.3 / s.dt));  // the initial overlaps relax; the pile flows
  return {sim.particles(), sim.box()};
}

template <int Dim>
Simulation<Dim> start_run(const Packing<Dim>& start, const ContactModel& model, Integrator integrator, double dt,
                          double nudge = 0.0) {
  SimulationSettings s = settings_for(model, dt, integrator);
  s.body_force = BodyForce::chute(24.0);
  ParticleColumns<Dim> p = start.particles;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> gauss;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.frozen[i] || nudge == 0.0) continue;
    p.pos_x[i] += nudge * gauss(rng);
    p.pos_z[i] += nudge * gauss(rng);
    if constexpr (Dim == 3) p.pos_y[i] += nudge * gauss(rng);
  }
  return Simulation<Dim>(std::move(p), start.box, s);
}

template <int Dim>
std::map<std::uint32_t, Vec3> mobile_positions(const Simulation<Dim>& sim) {
  std::map<std::uint32_t, Vec3> out;
  const auto& q = sim.particles();
  for (std::size_t i = 0; i < q.size(); ++i)
    if (!q.frozen[i])
      out[q.id[i].value] = {q.pos_x[i] + q.image_x[i] * sim.box().length_x,
                            Dim == 3 ? q.pos_y[i] + q.image_y[i] * sim.box().length_y : 0.0, q.pos_z[i]};
  return out;
}

template <int Dim>
std::map<std::uint32_t, Vec3> positions_after(const Packing<Dim>& start, const ContactModel& model, Integrator integrator,
                                              double dt, double time) {
  Simulation<Dim> sim = start_run(start, model, integrator, dt);
  sim.run(static_cast<std::uint64_t>(std::llround(time / dt)));
  return mobile_positions(sim);
}

struct Difference {
  double largest = 0.0, rms = 0.0;
};
Difference difference(const std::map<std::uint32_t, Vec3>& a, const std::map<std::uint32_t, Vec3>& b) {
  Difference d;
  for (const auto& [id, r] : a) {
    const double e = norm(r - b.at(id));
    d.largest = std::max(d.largest, e);
    d.rms += e * e;
  }
  d.rms = std::sqrt(d.rms / static_cast<double>(a.size()));
  return d;
}

// Chaos horizon: two runs at dt = 2.5e-5, one with every mobile particle displaced by 1e-12 d
// (Gaussian per axis), compared every 0.01 time units: the growth rate fitted to ln(difference)
// between 1e-10 and 1e-4 d, and the time at which the difference passes 1e-3 d.
template <int Dim>
void chaos_horizon(const Packing<Dim>& start, const ContactModel& model, const std::string& law, double longest) {
  const double dt = 2.5e-5, every = 0.01;
  Simulation<Dim> plain = start_run(start, model, Integrator::gear3, dt);
  Simulation<Dim> nudged = start_run(start, model, Integrator::gear3, dt, 1e-12);
  std::vector<double> ts, logs;
  double horizon = -1.0, previous_t = 0.0, previous_d = 1e-12;
  for (double t = every; t <= longest + 1e-9; t += every) {
    plain.run(static_cast<std::uint64_t>(std::llround(every / dt)));
    nudged.run(static_cast<std::uint64_t>(std::llround(every / dt)));
    const double d = difference(mobile_positions(nudged), mobile_positions(plain)).largest;
    if (d > 1e-10 && d < 1e-4) {
      ts.push_back(t);
      logs.push_back(std::log(d));
    }
    if (d >= 1e-3) {
      horizon = previous_t + (t - previous_t) * std::log(1e-3 / previous_d) / std::log(d / previous_d);
      break;
    }
    previous_t = t;
    previous_d = d;
  }
  double rate = 0.0;
  if (ts.size() >= 2) {
    double mt = 0.0, ml = 0.0;
    for (std::size_t k = 0; k < ts.size(); ++k) {
      mt += ts[k] / static_cast<double>(ts.size());
      ml += logs[k] / static_cast<double>(ts.size());
    }
    double num = 0.0, den = 0.0;
    for (std::size_t k = 0; k < ts.size(); ++k) {
      num += (ts[k] - mt) * (logs[k] - ml);
      den += (ts[k] - mt) * (ts[k] - mt);
    }
    rate = num / den;
  }
  emit({"packing", law, Dim, "gear3", dt, "growth_rate_per_time", rate, 0.0, 0.0, 0.0});
  // Measured when reached within `longest`, else -1; and ln(1e9) / rate either way.
  emit({"packing", law, Dim, "gear3", dt, "horizon_1e-12_to_1e-3", horizon, 0.0, 0.0, 0.0});
  emit({"packing", law, Dim, "gear3", dt, "horizon_from_rate", std::log(1e9) / rate, 0.0, 0.0, 0.0});
}

template <int Dim>
void packing(const std::string& law, bool quick) {
  const ContactModel model = contact_preset(law);
  const Packing<Dim> start = settled_packing<Dim>(model);
  const double time = 0.05;
  const double ref_dt = g_nominal_dt.back() / 16;
  chaos_horizon(start, model, law, quick ? 0.3 : 3.0);
  const auto reference = positions_after(start, model, Integrator::gear3, ref_dt, time);
  for (Integrator integrator : k_integrators)
    for (double dt : g_nominal_dt) {
      const auto run = positions_after(start, model, integrator, dt, time);
      const Difference d = difference(run, reference);
      const double cost = g_cost[cost_key(law, integrator, dt)];
      emit({"packing", law, Dim, name_of(integrator), dt, "position_largest", d.largest, 0.0, d.largest, cost});
      emit({"packing", law, Dim, name_of(integrator), dt, "position_rms", d.rms, 0.0, d.rms, cost});
    }
}

// --- precision: single against double ------------------------------------------------------------
// (1) Speed of the law alone: the scalar law code over a million synthetic touching contacts in
//     an `omp simd` loop over arrays of kinematics, R = double and R = float, the compiler free to
//     vectorise (the kernel's own AVX-512 path, Double8, is double only; a Float16 twin does not
//     exist).
// (2) Accuracy: a head-on collision integrated by velocity Verlet entirely in R (positions,
//     velocities, law), with the pair placed at x = 5, 100 and 1000 d; and the force of a sphere
//     resting on another at height z (equilibrium overlap m g / k_n = 5e-6 d), whose overlap R
//     must resolve.
template <class R, class Law>
double law_ns_per_contact(const Law& law, int contacts, int repeats) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<ContactKinematicsT<R>> k(static_cast<std::size_t>(contacts));
  std::vector<Vec3T<R>> shear(k.size());
  std::vector<ContactResultT<R>> out(k.size());
  for (auto& c : k) {
    const Vec3 dir = Vec3{u(rng), u(rng), u(rng)};
    const Vec3 r = (0.99 / norm(dir)) * dir;
    c.r12 = {R(r.x), R(r.y), R(r.z)};
    c.dist_sq = dot(c.r12, c.r12);
    c.radius_i = c.radius_j = R(0.5);
    c.inv_mass_i = c.inv_mass_j = R(1.0);
    c.v12 = {R(u(rng)), R(u(rng)), R(u(rng))};
    c.omega_i = {R(u(rng)), R(u(rng)), R(u(rng))};
    c.omega_j = {R(u(rng)), R(u(rng)), R(u(rng))};
  }
  for (auto& s : shear) s = {R(1e-3 * u(rng)), R(1e-3 * u(rng)), R(1e-3 * u(rng))};
  double best = 1e300;
  for (int rep = 0; rep < repeats; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
#pragma omp simd
    for (std::size_t c = 0; c < k.size(); ++c) law.template evaluate<true>(k[c], shear[c], 1e-4, out[c]);
    best = std::min(best, seconds_since(t0));
  }
  double sink = 0.0;
  for (const auto& o : out) sink += static_cast<double>(o.force_i.x);
  if (sink == 12345.678) std::puts("");
  return best / static_cast<double>(contacts) * 1e9;
}

template <class R>
double head_on_in(R x0, const ContactModel& model, double dt_in) {
  PaperLaw<ForceShape::linear, false, false> law{model.k_n, 0.0, model.damping_n, 0.0, 0.0};
  const R dt = R(dt_in);
  R xa = x0, xb = x0 + R(1.0) + R(10.37 * dt_in), va = R(0.5), vb = R(-0.5), fa = R(0.0);
  bool touched = false;
  for (int step = 0; step < 1000000; ++step) {
    va += R(0.5) * dt * fa;
    vb -= R(0.5) * dt * fa;
    xa += dt * va;
    xb += dt * vb;
    const R dist = xb - xa;
    fa = R(0.0);
    if (dist < R(1.0)) {
      touched = true;
      ContactKinematicsT<R> k;
      k.r12 = {xa - xb, R(0.0), R(0.0)};
      k.dist_sq = dist * dist;
      k.radius_i = k.radius_j = R(0.5);
      k.inv_mass_i = k.inv_mass_j = R(1.0);
      k.v12 = {va - vb, R(0.0), R(0.0)};
      Vec3T<R> shear{};
      ContactResultT<R> res;
      law.template evaluate<true>(k, shear, dt_in, res);
      fa = res.force_i.x;
    } else if (touched) {
      break;
    }
    va += R(0.5) * dt * fa;
    vb -= R(0.5) * dt * fa;
  }
  return static_cast<double>(vb - va);
}

template <class R>
double resting_force_error(double z) {
  // A sphere at rest on a frozen one at height z: the overlap 5e-6 d must come out of two
  // coordinates near z; the force should be the weight, 1.
  const double k_n = 2e5;
  const double delta = 1.0 / k_n;
  const R lower = R(z), upper = R(z + 1.0 - delta);
  const R overlap = R(1.0) - (upper - lower);
  return std::fabs(static_cast<double>(R(k_n) * overlap) - 1.0);
}

void precision(bool quick) {
  const ContactModel model = contact_preset("3d-hertz");
  const PaperLaw<ForceShape::hertz, true, false> law{model.k_n, model.k_t, model.damping_n, model.damping_t, model.mu};
  const int contacts = quick ? 200000 : 1000000;
  double ns_double = 1e300, ns_float = 1e300;
  for (int round = 0; round < 3; ++round) {  // in turns, against drifts in the machine's load
    ns_double = std::min(ns_double, law_ns_per_contact<double>(law, contacts, 5));
    ns_float = std::min(ns_float, law_ns_per_contact<float>(law, contacts, 5));
  }
  emit({"precision", "3d-hertz", 3, "double", 0.0, "law_ns_per_contact", ns_double, 0.0, 0.0, 0.0});
  emit({"precision", "3d-hertz", 3, "float", 0.0, "law_ns_per_contact", ns_float, 0.0, 0.0, 0.0});
  // e_n of one impact phase (10.37 steps to contact), so the O(dt) phase error is common to both
  // precisions: the error reported is float against double.
  const ContactModel linear = contact_preset("2d-linear");
  for (double x0 : {5.0, 100.0, 1000.0}) {
    const double e_double = head_on_in<double>(x0, linear, 1e-4);
    const double e_float = head_on_in<float>(static_cast<float>(x0), linear, 1e-4);
    const std::string metric = "e_n_at_x" + std::to_string(static_cast<int>(x0));
    emit({"precision", "2d-linear", 1, "double", 1e-4, metric, e_double, e_double, 0.0, 0.0});
    emit({"precision", "2d-linear", 1, "float", 1e-4, metric, e_float, e_double, std::fabs(e_float - e_double), 0.0});
  }
  for (double z : {1.0, 10.0, 100.0}) {
    emit({"precision", "2d-linear", 1, "double", 0.0, "resting_force_at_z" + std::to_string(static_cast<int>(z)),
          0.0, 1.0, resting_force_error<double>(z), 0.0});
    emit({"precision", "2d-linear", 1, "float", 0.0, "resting_force_at_z" + std::to_string(static_cast<int>(z)),
          0.0, 1.0, resting_force_error<float>(z), 0.0});
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string csv = "work_precision.csv";
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--quick") {
      quick = true;
    } else if (arg == "--csv" && a + 1 < argc) {
      csv = argv[++a];
    } else {
      std::cerr << "usage: work_precision [--quick] [--csv FILE]\n";
      return 2;
    }
  }
  if (quick) g_nominal_dt = {2e-4, 1e-4, 5e-5};
  // Velocity Verlet's e_n jumps by O(dt) with the impact phase even at dt = t_c / n: 16 phases
  // leave a quadrature error of the size of its own error (2d-linear at dt = 1e-4: 1.25e-5 with 16,
  // 2.7e-5 with 64), so 64; Gear's varies little with the phase.
  const int phases = quick ? 4 : 64, oblique_phases = quick ? 4 : 32;
  run_cost(quick);
  head_on<2>("2d-linear", phases);
  head_on<3>("3d-linear", phases);
  head_on<3>("3d-hertz", phases);
  for (double vt : {0.5, 2.0}) {
    oblique("3d-linear", vt, oblique_phases);
    oblique("3d-hertz", vt, oblique_phases);
  }
  packing<2>("2d-linear", quick);
  packing<3>("3d-linear", quick);
  packing<3>("3d-hertz", quick);
  precision(quick);
  std::ofstream out(csv);
  out << "scene,law,dim,integrator,dt,metric,value,reference,error,cost_s_per_time_per_particle\n";
  out.precision(10);
  for (const Row& r : g_rows)
    out << r.scene << ',' << r.law << ',' << r.dim << ',' << r.integrator << ',' << r.dt << ',' << r.metric << ','
        << r.value << ',' << r.reference << ',' << r.error << ',' << r.cost << '\n';
  std::cout << "wrote " << csv << " (" << g_rows.size() << " rows)\n";
  return 0;
}
