// Decides, from the time series of kinetic energy and mass flux and the packing fraction next to
// the base, whether a chute flow is still developing, steady, stopped, lifted off the base or
// accelerating without bound.
//
// The series is cut into windows of equal length; each window's mean carries a standard error from
// block averages inside it (10 blocks). Rules, checked whenever a window closes (docs/chute.md):
//   stopped      the last two windows have kinetic energy per particle below k_stopped_energy, or
//                (when a stopped flux is set) a flux whose magnitude plus twice its error is below
//                it: a pile whose contacts still ring (Hertz dashpots damp slow modes weakly, so
//                KE/N can stay near 1e-4 for millions of steps) but does not flow;
//   lifted_off   the paper's theta_max: the flow lifts off the base and accelerates. The last
//                window's base-layer packing fraction (layer_packing.hpp) is more than
//                k_lift_off_below_bulk below the bulk's and more than k_lift_off_below_earlier
//                below the densest earlier window's (each by twice the combined error), and the
//                kinetic energy rose significantly over each of the last three window steps. A
//                flow spinning up from rest, or steady, dilates next to the base too, but with
//                its bulk, and so does one that accelerates by dilating as a whole; the margin
//                below the bulk clears those (docs/chute.md gives the measured gaps), so what it
//                finds is a layer come apart from the flow above. The rule needs no earlier layer means
//                (a run resumed from a checkpoint that has none is judged at its next window):
//                a landed pile's base layer is as dense as its bulk or denser;
//   steady       over the last three windows, successive means of both the kinetic energy and the
//                flux differ by less than three times their combined standard error (or 0.1 % of the
//                mean, whichever is larger: a floor for series with no noise at all); or, over the
//                last five windows, neither series has a trend: the least-squares slope of the
//                window means is within twice its error from their residuals (block errors miss
//                fluctuations slower than a block, which deep flows have);
//   accelerating the kinetic energy rose significantly (more than twice the combined error) over
//                each of the last four window steps, no rise smaller than the one before, and the
//                rms speed sqrt(2 KE/N m) is above max_speed. The rises alone cannot tell: a flow
//                started from rest also rises by ever larger steps for the first ~0.7 of its
//                relaxation time, which in the paper's cells is hundreds of t_0. The speed bound
//                (run.max_speed, 50 sqrt(g d) by default, several times what steady flows of the
//                paper's depths reach) is what says the flow has no steady state to reach.
// Lifted off and accelerating both say the tilt is above theta_max; lifted_off is checked first,
// since it is the paper's own criterion and needs no speed bound.
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "tools/chute/layer_packing.hpp"

namespace dem {

// The order is part of the checkpoint format (the state is stored as its number) and of
// tools/chute_analysis.py's FLOW_STATES: new states go at the end.
enum class FlowState { developing, steady, stopped, accelerating, lifted_off };
const char* flow_state_name(FlowState s);
// The verdicts that end a steady-mode run: stopped, accelerating, lifted off.
constexpr bool ends_steady_run(FlowState s) {
  return s == FlowState::stopped || s == FlowState::accelerating || s == FlowState::lifted_off;
}

class SteadyStateDetector {
  static constexpr double k_nan = std::numeric_limits<double>::quiet_NaN();

 public:
  static constexpr double k_stopped_energy = 1e-6;  // m g d per particle: speeds ~1e-3 sqrt(g d)
  static constexpr std::size_t k_trend_windows = 5;  // windows of the no-trend rule for steady
  static constexpr double k_lift_off_below_bulk = 0.06;     // relative: base layer below the bulk
  static constexpr double k_lift_off_below_earlier = 0.05;  // relative: below its densest earlier window
  static constexpr std::size_t k_lift_off_rises = 3;        // window steps of rising energy

  struct Window {
    double energy = 0.0, energy_error = 0.0, flux = 0.0, flux_error = 0.0;
    // Packing fractions of the base layer and the bulk (NaN: not measured in this window).
    double base_phi = k_nan, base_phi_error = k_nan, bulk_phi = k_nan, bulk_phi_error = k_nan;
  };

  SteadyStateDetector() = default;
  SteadyStateDetector(std::size_t samples_per_window, double max_speed, std::size_t blocks_per_window = 10);

  // The flux below which a window counts as not flowing (0: the energy rule alone). Not part of
  // the serialized state: the owner derives it from the scene and sets it again after a resume.
  void set_stopped_flux(double flux) { stopped_flux_ = flux; }
  // The config's run.max_speed, which a resume may change (the saved state keeps the old one).
  void set_max_speed(double speed) { max_speed_ = speed; }

  // One sample: kinetic energy per mobile particle (m g d), mass flux per unit width, and the
  // packing fractions next to the base and in the bulk (unmeasured: the lift-off rule waits).
  void add(double energy_per_particle, double flux, LayerPacking layers = {});

  FlowState state() const { return state_; }
  const std::vector<Window>& windows() const { return windows_; }
  // One line on the last windows, for progress lines and the run summary.
  std::string describe() const;

  std::string serialize() const;
  static SteadyStateDetector deserialize(const std::string& text);

 private:
  void close_window();
  FlowState judge() const;
  bool lifted_off() const;

  std::size_t samples_per_window_ = 0, blocks_per_window_ = 10;
  double max_speed_ = 50.0, stopped_flux_ = 0.0;
  std::vector<double> energy_, flux_, base_phi_, bulk_phi_;  // samples of the open window
  std::vector<Window> windows_;
  FlowState state_ = FlowState::developing;
};

}  // namespace dem
