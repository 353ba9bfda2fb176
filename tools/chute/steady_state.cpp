#include "tools/chute/steady_state.hpp"

#include "tools/chute/block_statistics.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace dem {
namespace {

bool flat(double a, double a_error, double b, double b_error) {
  const double allowed = std::max(3.0 * std::hypot(a_error, b_error), 1e-3 * std::max(std::abs(a), std::abs(b)));
  return std::abs(a - b) <= allowed;
}

// Whether the last n window means of one series show no trend: their least-squares slope against
// the window index is within twice its standard error, the error taken from the residuals. The
// residuals measure the scatter between windows, which includes fluctuations slower than a block
// (a deep flow's window means scatter several times more than their block errors say).
bool trendless(const std::vector<SteadyStateDetector::Window>& windows, std::size_t n,
               double SteadyStateDetector::Window::*mean) {
  const std::size_t first = windows.size() - n;
  const double t_mean = 0.5 * static_cast<double>(n - 1);
  double y_mean = 0.0;
  for (std::size_t i = 0; i < n; ++i) y_mean += windows[first + i].*mean / static_cast<double>(n);
  double stt = 0.0, sty = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) - t_mean;
    stt += t * t;
    sty += t * (windows[first + i].*mean - y_mean);
  }
  const double slope = sty / stt;
  double residuals = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double r = windows[first + i].*mean - y_mean - slope * (static_cast<double>(i) - t_mean);
    residuals += r * r;
  }
  const double slope_error = std::sqrt(residuals / static_cast<double>(n - 2) / stt);
  return std::abs(slope) <= 2.0 * slope_error;
}

// The kinetic energy rose from window a to window b by more than twice their combined error.
bool energy_rose(const SteadyStateDetector::Window& a, const SteadyStateDetector::Window& b) {
  return b.energy - a.energy > 2.0 * std::hypot(a.energy_error, b.energy_error);
}

}  // namespace

const char* flow_state_name(FlowState s) {
  switch (s) {
    case FlowState::developing: return "developing";
    case FlowState::steady: return "steady";
    case FlowState::stopped: return "stopped";
    case FlowState::accelerating: return "accelerating";
    case FlowState::lifted_off: return "lifted_off";
  }
  return "?";
}

SteadyStateDetector::SteadyStateDetector(std::size_t samples_per_window, double max_speed, std::size_t blocks_per_window)
    : samples_per_window_(samples_per_window), blocks_per_window_(blocks_per_window), max_speed_(max_speed) {
  if (blocks_per_window < 2 || samples_per_window < blocks_per_window)
    throw std::invalid_argument("steady-state detector: a window needs at least " + std::to_string(blocks_per_window) +
                                " samples (run.window_steps / measure.sample_every is " +
                                std::to_string(samples_per_window) + ")");
}

void SteadyStateDetector::add(double energy_per_particle, double flux, LayerPacking layers) {
  energy_.push_back(energy_per_particle);
  flux_.push_back(flux);
  base_phi_.push_back(layers.base);
  bulk_phi_.push_back(layers.bulk);
  if (energy_.size() == samples_per_window_) close_window();
}

void SteadyStateDetector::close_window() {
  Window w;
  const MeanAndError energy = block_mean(energy_, blocks_per_window_), flux = block_mean(flux_, blocks_per_window_);
  w.energy = energy.mean;
  w.energy_error = energy.error;
  w.flux = flux.mean;
  w.flux_error = flux.error;
  // The layer means of the samples that measured them: after a resume from a checkpoint without
  // them, the open window's earlier samples have none.
  auto measured = [](const std::vector<double>& v) {
    std::vector<double> out;
    for (double x : v)
      if (std::isfinite(x)) out.push_back(x);
    return out;
  };
  const std::vector<double> base = measured(base_phi_), bulk = measured(bulk_phi_);
  if (base.size() >= blocks_per_window_ && bulk.size() >= blocks_per_window_) {
    const MeanAndError b = block_mean(base, blocks_per_window_), u = block_mean(bulk, blocks_per_window_);
    w.base_phi = b.mean;
    w.base_phi_error = b.error;
    w.bulk_phi = u.mean;
    w.bulk_phi_error = u.error;
  }
  windows_.push_back(w);
  energy_.clear();
  flux_.clear();
  base_phi_.clear();
  bulk_phi_.clear();
  state_ = judge();
}

FlowState SteadyStateDetector::judge() const {
  const std::size_t k = windows_.size();
  auto still = [&](const Window& w) {
    return w.energy < k_stopped_energy || (stopped_flux_ > 0.0 && std::abs(w.flux) + 2.0 * w.flux_error < stopped_flux_);
  };
  if (k >= 2 && still(windows_[k - 1]) && still(windows_[k - 2])) return FlowState::stopped;
  if (lifted_off()) return FlowState::lifted_off;
  if (k >= 5) {
    bool rising = true;
    double previous_rise = 0.0;
    for (std::size_t w = k - 4; w < k && rising; ++w) {
      const Window& a = windows_[w - 1];
      const Window& b = windows_[w];
      const double rise = b.energy - a.energy;
      rising = energy_rose(a, b) && rise >= previous_rise;
      previous_rise = rise;
    }
    if (rising && std::sqrt(2.0 * windows_[k - 1].energy) > max_speed_) return FlowState::accelerating;
  }
  if (k >= 3) {
    const Window &a = windows_[k - 3], &b = windows_[k - 2], &c = windows_[k - 1];
    if (flat(a.energy, a.energy_error, b.energy, b.energy_error) && flat(b.energy, b.energy_error, c.energy, c.energy_error) &&
        flat(a.flux, a.flux_error, b.flux, b.flux_error) && flat(b.flux, b.flux_error, c.flux, c.flux_error))
      return FlowState::steady;
  }
  if (k >= k_trend_windows && trendless(windows_, k_trend_windows, &Window::energy) &&
      trendless(windows_, k_trend_windows, &Window::flux))
    return FlowState::steady;
  return FlowState::developing;
}

// The lift-off rule (header): the base layer far below the bulk and below its own densest earlier
// window, while the energy rises window after window.
bool SteadyStateDetector::lifted_off() const {
  const std::size_t k = windows_.size();
  if (k < k_lift_off_rises + 1) return false;
  for (std::size_t w = k - k_lift_off_rises; w < k; ++w)
    if (!energy_rose(windows_[w - 1], windows_[w])) return false;
  const Window& last = windows_.back();
  if (!std::isfinite(last.base_phi) || !std::isfinite(last.bulk_phi)) return false;
  auto below = [&](double reference, double reference_error, double fraction) {
    const double limit = (1.0 - fraction) * reference;
    const double error = std::hypot(last.base_phi_error, (1.0 - fraction) * reference_error);
    return last.base_phi + 2.0 * error < limit;
  };
  if (!below(last.bulk_phi, last.bulk_phi_error, k_lift_off_below_bulk)) return false;
  const Window* densest = nullptr;
  for (std::size_t w = 0; w + 1 < k; ++w)
    if (std::isfinite(windows_[w].base_phi) && (!densest || windows_[w].base_phi > densest->base_phi))
      densest = &windows_[w];
  return !densest || below(densest->base_phi, densest->base_phi_error, k_lift_off_below_earlier);
}

std::string SteadyStateDetector::describe() const {
  std::ostringstream s;
  s << flow_state_name(state_);
  if (!windows_.empty()) {
    const Window& w = windows_.back();
    s.precision(4);
    s << " (window " << windows_.size() << ": KE/N " << w.energy << " +- " << w.energy_error << ", flux " << w.flux
      << " +- " << w.flux_error;
    if (std::isfinite(w.base_phi) && std::isfinite(w.bulk_phi))
      s << ", phi next to the base " << w.base_phi << " against the bulk's " << w.bulk_phi;
    s << ")";
  }
  return s.str();
}

std::string SteadyStateDetector::serialize() const {
  std::ostringstream o;
  o << std::hexfloat << "detector " << samples_per_window_ << ' ' << blocks_per_window_ << ' ' << max_speed_ << ' '
    << static_cast<int>(state_) << ' ' << windows_.size() << ' ' << energy_.size();
  for (const Window& w : windows_) o << ' ' << w.energy << ' ' << w.energy_error << ' ' << w.flux << ' ' << w.flux_error;
  for (std::size_t k = 0; k < energy_.size(); ++k) o << ' ' << energy_[k] << ' ' << flux_[k];
  // The layer means after the fields above, so that a reader of the older text (and
  // tools/chute_analysis.py, which reads the window means by position) still finds them there.
  o << " layers";
  for (const Window& w : windows_) o << ' ' << w.base_phi << ' ' << w.base_phi_error << ' ' << w.bulk_phi << ' ' << w.bulk_phi_error;
  for (std::size_t k = 0; k < base_phi_.size(); ++k) o << ' ' << base_phi_[k] << ' ' << bulk_phi_[k];
  o << '\n';
  return o.str();
}

SteadyStateDetector SteadyStateDetector::deserialize(const std::string& text) {
  std::istringstream in(text);
  std::string tag;
  in >> tag;
  if (tag != "detector") throw std::runtime_error("not a steady-state detector state");
  auto number = [&]() {
    std::string word;
    if (!(in >> word)) throw std::runtime_error("steady-state detector state is truncated");
    char* end = nullptr;
    const double v = std::strtod(word.c_str(), &end);
    if (end == word.c_str() || *end != '\0') throw std::runtime_error("steady-state detector state has a bad number");
    return v;
  };
  SteadyStateDetector d;
  d.samples_per_window_ = static_cast<std::size_t>(number());
  d.blocks_per_window_ = static_cast<std::size_t>(number());
  d.max_speed_ = number();
  const double state = number();
  if (!(state >= 0.0 && state <= static_cast<double>(FlowState::lifted_off)) || state != std::floor(state))
    throw std::runtime_error("steady-state detector state names no flow state");
  d.state_ = static_cast<FlowState>(static_cast<int>(state));
  const auto windows = static_cast<std::size_t>(number()), open = static_cast<std::size_t>(number());
  for (std::size_t w = 0; w < windows; ++w) {
    Window x;
    x.energy = number();
    x.energy_error = number();
    x.flux = number();
    x.flux_error = number();
    d.windows_.push_back(x);
  }
  for (std::size_t k = 0; k < open; ++k) {
    d.energy_.push_back(number());
    d.flux_.push_back(number());
  }
  // A state written before the layer means has none: its windows and open samples stay unmeasured.
  std::string word;
  if (in >> word) {
    if (word != "layers") throw std::runtime_error("steady-state detector state has '" + word + "' where its layer means belong");
    for (Window& x : d.windows_) {
      x.base_phi = number();
      x.base_phi_error = number();
      x.bulk_phi = number();
      x.bulk_phi_error = number();
    }
    for (std::size_t k = 0; k < open; ++k) {
      d.base_phi_.push_back(number());
      d.bulk_phi_.push_back(number());
    }
    if (in >> word) throw std::runtime_error("steady-state detector state has more values than it says");
  } else {
    d.base_phi_.assign(open, k_nan);
    d.bulk_phi_.assign(open, k_nan);
  }
  return d;
}

}  // namespace dem
