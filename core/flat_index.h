#pragma once
// An open-addressing hash map from 64-bit keys to dense indices 0, 1, 2, ...
// in the order the keys are first inserted: the voxel and cell grids of
// depth fusion look a key up per point, and std::unordered_map's node per
// key (an allocation and a pointer chase) was most of that cost.

#include <cstdint>
#include <vector>

namespace seereach {

class FlatIndex {
 public:
  // Room for `expected` keys before the table grows.
  explicit FlatIndex(size_t expected = 16) { Rehash(Capacity(expected)); }

  // The index of `key`, inserting it as the next index when new; `inserted`
  // (optional) says which.
  int Insert(uint64_t key, bool* inserted = nullptr) {
    if (2 * (size_ + 1) > slots_.size()) Rehash(2 * slots_.size());
    size_t s = Slot(key);
    while (slots_[s].index >= 0) {
      if (slots_[s].key == key) {
        if (inserted) *inserted = false;
        return slots_[s].index;
      }
      s = (s + 1) & mask_;
    }
    slots_[s] = {key, static_cast<int>(size_)};
    if (inserted) *inserted = true;
    return static_cast<int>(size_++);
  }

  // The index of `key`, or -1.
  int Find(uint64_t key) const {
    for (size_t s = Slot(key);; s = (s + 1) & mask_) {
      if (slots_[s].index < 0) return -1;
      if (slots_[s].key == key) return slots_[s].index;
    }
  }

  size_t size() const { return size_; }

 private:
  struct Entry {
    uint64_t key = 0;
    int index = -1;
  };

  static size_t Capacity(size_t expected) {
    size_t c = 16;
    while (c < 2 * expected) c *= 2;
    return c;
  }
  size_t Slot(uint64_t key) const {
    // Fibonacci hashing: the top bits of the product spread grid keys well.
    return static_cast<size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_) & mask_;
  }
  void Rehash(size_t capacity) {
    std::vector<Entry> old;
    old.swap(slots_);
    slots_.assign(capacity, Entry{});
    mask_ = capacity - 1;
    shift_ = 64;
    for (size_t c = capacity; c > 1; c /= 2) --shift_;
    for (const Entry& e : old) {
      if (e.index < 0) continue;
      size_t s = Slot(e.key);
      while (slots_[s].index >= 0) s = (s + 1) & mask_;
      slots_[s] = e;
    }
  }

  std::vector<Entry> slots_;
  size_t mask_ = 0;
  int shift_ = 64;
  size_t size_ = 0;
};

}  // namespace seereach
