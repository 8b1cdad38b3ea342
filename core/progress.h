#pragma once
// Progress on long work: a single updating line on stderr when stderr is a
// terminal, nothing otherwise (logs stay clean in batch jobs). Thread-safe.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace seereach {

class Progress {
 public:
  Progress(std::string label, size_t total);
  ~Progress();
  void Advance(size_t n = 1);
  void Finish();
  static bool StderrIsTerminal();

 private:
  void Draw(size_t done, bool final_line);

  std::string label_;
  size_t total_;
  std::atomic<size_t> done_{0};
  bool enabled_;
  bool finished_ = false;
  std::mutex mutex_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace seereach
