#pragma once
// Shared by the dataset writer and readers (dataset/dataset_hdf5.cc) and the
// trainer's reader (trainer/dataset_reader.cc): an HDF5 identifier closed by
// its own close function, and the native memory type of each element type.
// Include only where libhdf5's headers are on the include path.

#include <hdf5.h>

#include <cstdint>
#include <type_traits>

namespace seereach::dataset {

class Hdf5Handle {
 public:
  Hdf5Handle() = default;
  Hdf5Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Hdf5Handle() { Reset(); }
  Hdf5Handle(Hdf5Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Hdf5Handle& operator=(Hdf5Handle&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = o.id_;
      close_ = o.close_;
      o.id_ = -1;
    }
    return *this;
  }
  Hdf5Handle(const Hdf5Handle&) = delete;
  Hdf5Handle& operator=(const Hdf5Handle&) = delete;
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  void Reset() {
    if (id_ >= 0 && close_) close_(id_);
    id_ = -1;
  }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// The HDF5 memory type of T (the H5T_NATIVE_* values are run-time ids).
template <typename T>
hid_t Hdf5NativeType() {
  if constexpr (std::is_same_v<T, uint8_t>) {
    return H5T_NATIVE_UINT8;
  } else if constexpr (std::is_same_v<T, int8_t>) {
    return H5T_NATIVE_INT8;
  } else if constexpr (std::is_same_v<T, uint16_t>) {
    return H5T_NATIVE_UINT16;
  } else if constexpr (std::is_same_v<T, int32_t>) {
    return H5T_NATIVE_INT32;
  } else if constexpr (std::is_same_v<T, float>) {
    return H5T_NATIVE_FLOAT;
  } else {
    static_assert(std::is_same_v<T, double>, "no HDF5 native type for T");
    return H5T_NATIVE_DOUBLE;
  }
}

}  // namespace seereach::dataset
