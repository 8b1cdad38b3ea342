#include "core/blas_threads.h"

#include <dlfcn.h>

namespace seereach {

bool SetBlasThreads(int threads) {
  using SetThreads = void (*)(int);
  void* set = ::dlsym(RTLD_DEFAULT, "openblas_set_num_threads");
  if (!set) return false;
  reinterpret_cast<SetThreads>(set)(threads);
  return true;
}

}  // namespace seereach
