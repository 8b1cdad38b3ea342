#pragma once
// Deep validation of a capture session: everything LoadSession checks, plus
// the files behind it (exist, decode, sizes, depth bit depth), covariance
// sanity, annotation geometry and identity. Reports every problem found,
// not only the first; never throws for bad input.

#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"

namespace seereach {

struct ValidateOptions {
  int num_threads = 1;      // views are checked in parallel; output order is fixed
  bool check_files = true;  // decode images and depth maps
  bool show_progress = true;

  bool IsValid(std::string* error) const;
};

struct ValidationReport {
  std::vector<Issue> errors;
  std::vector<Issue> warnings;
  int num_cameras = 0;
  int num_views = 0;
  int num_annotations = 0;
  int num_images_checked = 0;
  int num_depth_checked = 0;
  bool valid() const { return errors.empty(); }
  std::string Summary() const;
};

ValidationReport ValidateSession(const std::filesystem::path& session_dir, const ValidateOptions& options = {});

// Checks a 6x6 (or any square) covariance: finite, symmetric within a
// relative 1e-9, positive semi-definite within a relative -1e-12. Returns an
// empty string when fine, else the reason.
std::string CheckCovariance(const Eigen::MatrixXd& covariance);

}  // namespace seereach
