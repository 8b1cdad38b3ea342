// A session directory: session.json, a NUL byte, annotations.json (absent
// when the input has no NUL), loaded as `seereach validate` and every stage
// load it.
#include <filesystem>

#include "core/error.h"
#include "core/session.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  namespace fs = std::filesystem;
  const auto [session_json, annotations_json] = fuzz::SplitAtNul(data, size);
  const fs::path dir = fuzz::ScratchDir() / "session";
  fs::create_directories(dir);
  fuzz::WriteScratch("session/session.json", session_json);
  const fs::path annotations = dir / kAnnotationsFileName;
  if (annotations_json.empty()) {
    fs::remove(annotations);
  } else {
    fuzz::WriteScratch("session/annotations.json", annotations_json);
  }
  try {
    LoadSession(dir);
  } catch (const InputError&) {
  }
  return 0;
}
