// libtorch's thread pools are sized once per process, before any parallel
// work (set_num_interop_threads aborts afterwards): a global test
// environment does it before the first test.

#include <gtest/gtest.h>
#include <torch/utils.h>

namespace {

class TorchEnvironment : public ::testing::Environment {
 public:
  void SetUp() override {
    torch::set_num_threads(2);
    torch::set_num_interop_threads(1);
  }
};

const auto* const kEnvironment = ::testing::AddGlobalTestEnvironment(new TorchEnvironment);

}  // namespace
