// Block averages, the one implementation the driver's measurements share (the steady-state
// detector's windows, the depth profiles, the summary's flux): a series of correlated samples is
// cut into equal consecutive blocks; blocks longer than the correlation time are independent, so
// the standard error of the mean is that of the block means, std / sqrt(blocks - 1).
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace dem {

struct MeanAndError {
  double mean = std::numeric_limits<double>::quiet_NaN();
  double error = std::numeric_limits<double>::quiet_NaN();  // NaN with fewer than 2 values
  std::size_t count = 0;                                    // the finite values used
};

// Mean and standard error of the mean of the finite values (a slice empty in some block has no
// value there): sqrt(sum (v - mean)^2 / (count (count - 1))).
inline MeanAndError mean_and_error(const std::vector<double>& values) {
  MeanAndError out;
  double sum = 0.0;
  for (double v : values)
    if (std::isfinite(v)) {
      sum += v;
      ++out.count;
    }
  if (out.count == 0) return out;
  out.mean = sum / static_cast<double>(out.count);
  if (out.count < 2) return out;
  double squares = 0.0;
  for (double v : values)
    if (std::isfinite(v)) squares += (v - out.mean) * (v - out.mean);
  out.error = std::sqrt(squares / (static_cast<double>(out.count) * static_cast<double>(out.count - 1)));
  return out;
}

// The means of `blocks` equal consecutive blocks of the samples (a remainder of fewer than
// `blocks` samples at the end is left out).
inline std::vector<double> block_means(const std::vector<double>& samples, std::size_t blocks) {
  const std::size_t per_block = samples.size() / blocks;
  std::vector<double> means(blocks, 0.0);
  if (per_block == 0) return std::vector<double>(blocks, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t b = 0; b < blocks; ++b) {
    for (std::size_t k = b * per_block; k < (b + 1) * per_block; ++k) means[b] += samples[k];
    means[b] /= static_cast<double>(per_block);
  }
  return means;
}

// The block mean of a series and its standard error.
inline MeanAndError block_mean(const std::vector<double>& samples, std::size_t blocks) {
  return mean_and_error(block_means(samples, blocks));
}

}  // namespace dem
