#include "tools/chute/progress_line.hpp"

#include <unistd.h>

#include <cstdio>

namespace dem {
namespace {

std::string clock_text(double seconds) {
  if (!(seconds >= 0.0) || seconds > 1e8) return "--:--:--";
  const auto s = static_cast<long>(seconds);
  char text[32];
  std::snprintf(text, sizeof text, "%02ld:%02ld:%02ld", s / 3600, (s / 60) % 60, s % 60);
  return text;
}

}  // namespace

ProgressLine::ProgressLine(std::uint64_t plain_every, std::uint64_t start_step)
    : terminal_(isatty(STDOUT_FILENO) == 1),
      plain_every_(plain_every),
      start_step_(start_step),
      last_plain_(start_step - start_step % plain_every),  // lines at multiples of the interval, resumed too
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_),
      last_step_seen_(start_step) {}

double ProgressLine::steps_per_second() const {
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  return seconds > 0.0 ? static_cast<double>(last_step_seen_ - start_step_) / seconds : 0.0;
}

void ProgressLine::update(std::uint64_t step, std::uint64_t last_step, double time, double energy_per_particle,
                          const std::string& state) {
  last_step_seen_ = step;
  const auto now = std::chrono::steady_clock::now();
  if (terminal_ && now - last_draw_ < std::chrono::milliseconds(200) && step < last_step) return;
  if (!terminal_ && step - last_plain_ < plain_every_ && step < last_step) return;
  const double rate = steps_per_second();
  const double eta = rate > 0.0 ? static_cast<double>(last_step - step) / rate : -1.0;
  std::printf("%sstep %llu/%llu  t = %.2f  %.0f steps/s  ETA %s  KE/N %.4g  %s%s", terminal_ ? "\r\033[K" : "",
              static_cast<unsigned long long>(step), static_cast<unsigned long long>(last_step), time, rate,
              clock_text(eta).c_str(), energy_per_particle, state.c_str(), terminal_ ? "" : "\n");
  std::fflush(stdout);
  last_draw_ = now;
  last_plain_ = step - step % plain_every_;
  drawn_ = true;
}

void ProgressLine::finish() {
  if (terminal_ && drawn_) std::printf("\n");
  drawn_ = false;
}

}  // namespace dem
