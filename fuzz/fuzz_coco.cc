// `seereach import coco` of an arbitrary file into a fixed synthetic session
// (four views, no annotations); odd-sized inputs take --skip-unmatched. The
// session is written again after each input, so every input meets the same
// session.
#include <filesystem>

#include "core/error.h"
#include "core/session.h"
#include "core/synthetic.h"
#include "fuzz/fuzz_support.h"
#include "io/coco_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  namespace fs = std::filesystem;
  static const Session session = [] {
    SyntheticSessionOptions o;
    o.num_views = 4;
    o.with_annotations = false;
    return MakeSyntheticSession(o).session;
  }();
  const fs::path dir = fuzz::ScratchDir() / "session";
  fs::remove_all(dir);
  SaveSession(session, dir);
  CocoImportOptions o;
  o.annotations_file = fuzz::WriteScratch("coco.json", std::string_view(reinterpret_cast<const char*>(data), size));
  o.session_dir = dir;
  o.skip_unmatched = size % 2 == 1;
  o.rejects_file = fuzz::ScratchDir() / "rejects.json";
  try {
    ImportCocoAnnotations(o);
  } catch (const InputError&) {
  } catch (const UsageError&) {
  }
  return 0;
}
