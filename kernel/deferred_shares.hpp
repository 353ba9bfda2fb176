// Per-thread buffers of the contact shares a chunk of pairs cannot add into the columns itself.
//
// Every particle's force is its body force plus its contacts' shares added one by one in pair
// order, whatever the thread count and wherever the chunks are cut. Pairs are sorted by pair_i
// and pair_j > pair_i, so a particle's shares come in pair order through the chunks in chunk
// order: the lowest chunk naming it (ChunkPlan::first_chunk) adds its shares straight into the
// columns, and every later chunk appends its shares here, in its pair order, to be added after
// the barrier in chunk order. Only the particles that two chunks name (a band at each chunk
// boundary and across the periodic wrap) have deferred shares: a few per cent of the contacts.
// No atomics, and the result is the bits of one thread: that is what lets the chunks be cut by
// measured speed (ChunkPlan::chunk_share).
#pragma once

#include <algorithm>
#include <cstddef>
#include <memory>
#include <utility>
#include <vector>

#include "soa/particle_id.hpp"

namespace dem {

struct DeferredShare {
  ParticleIndex slot;
  double force[3], torque[3];
};

// An append-only buffer with the append inlined (std::vector's push_back, with its reallocation
// path, was a call per share in the pair loop).
class ShareBuffer {
 public:
  ShareBuffer() = default;
  ShareBuffer(ShareBuffer&& o) noexcept
      : data_(std::move(o.data_)), size_(std::exchange(o.size_, 0)), capacity_(std::exchange(o.capacity_, 0)) {}
  ShareBuffer& operator=(ShareBuffer&& o) noexcept {
    data_ = std::move(o.data_);
    size_ = std::exchange(o.size_, 0);
    capacity_ = std::exchange(o.capacity_, 0);
    return *this;
  }

  void clear() { size_ = 0; }
  void reserve(std::size_t n) {
    if (n > capacity_) reallocate(n);
  }
  [[gnu::always_inline]] void push_back(const DeferredShare& s) {
    if (size_ == capacity_) [[unlikely]]
      reallocate(2 * capacity_ + 64);
    data_[size_++] = s;
  }
  const DeferredShare* begin() const { return data_.get(); }
  const DeferredShare* end() const { return data_.get() + size_; }
  std::size_t bytes() const { return capacity_ * sizeof(DeferredShare); }

 private:
  void reallocate(std::size_t n) {
    std::unique_ptr<DeferredShare[]> grown(new DeferredShare[n]);  // default-initialised: no zeroing
    std::copy(data_.get(), data_.get() + size_, grown.get());
    data_ = std::move(grown);
    capacity_ = n;
  }
  std::unique_ptr<DeferredShare[]> data_;
  std::size_t size_ = 0, capacity_ = 0;
};

struct DeferredShares {
  std::vector<ShareBuffer> chunks;  // one per chunk; chunk 0 never defers

  void resize(std::size_t count) { chunks.resize(count); }

  std::size_t bytes() const {
    std::size_t total = 0;
    for (const ShareBuffer& c : chunks) total += c.bytes();
    return total;
  }
};

}  // namespace dem
