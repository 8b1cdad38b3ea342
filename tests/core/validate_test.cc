// ValidateSession: the shipped sample is valid, and each check fires
// exactly where expected (one error, with its file, item and field) on a
// synthetic session that is valid before the edit.

#include "core/session_validate.h"

#include <stdlib.h>

#include <filesystem>
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/atomic_file.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/session.h"
#include "core/synthetic.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kSample = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

ValidateOptions Quiet(int threads = 1) {
  ValidateOptions o;
  o.num_threads = threads;
  o.show_progress = false;
  return o;
}

std::string Describe(const ValidationReport& r) {
  std::string out;
  for (const Issue& i : r.errors) out += "error: " + i.ToString() + "\n";
  for (const Issue& i : r.warnings) out += "warning: " + i.ToString() + "\n";
  return out;
}

TEST(Validate, SampleSessionIsValid) {
  const ValidationReport r = ValidateSession(kSample, Quiet());
  EXPECT_TRUE(r.valid()) << Describe(r);
  EXPECT_TRUE(r.warnings.empty()) << Describe(r);
  const Json s = ReadJsonFile(kSample / kSessionFileName);
  const Json a = ReadJsonFile(kSample / kAnnotationsFileName);
  EXPECT_EQ(r.num_cameras, static_cast<int>(s["cameras"].size()));
  EXPECT_EQ(r.num_views, static_cast<int>(s["views"].size()));
  EXPECT_EQ(r.num_annotations, static_cast<int>(a["annotations"].size()));
  EXPECT_EQ(r.num_images_checked, r.num_views);
  EXPECT_EQ(r.num_depth_checked, r.num_views);
}

TEST(Validate, OptionsAreChecked) {
  std::string error;
  EXPECT_TRUE(Quiet().IsValid(&error));
  ValidateOptions bad = Quiet();
  bad.num_threads = 0;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_FALSE(error.empty());
  EXPECT_THROW(ValidateSession(kSample, bad), UsageError);
}

TEST(CheckCovariance, AcceptsPsdAndRejectsTheRest) {
  EXPECT_EQ(CheckCovariance(Eigen::MatrixXd::Identity(6, 6)), "");
  EXPECT_EQ(CheckCovariance(Eigen::MatrixXd::Zero(6, 6)), "");  // exact pose
  Eigen::MatrixXd singular = Eigen::MatrixXd::Zero(3, 3);
  singular(0, 0) = singular(0, 1) = singular(1, 0) = singular(1, 1) = 2.0;  // rank 1
  EXPECT_EQ(CheckCovariance(singular), "");
  Eigen::MatrixXd asym = Eigen::MatrixXd::Identity(6, 6);
  asym(0, 1) = 0.1;
  EXPECT_EQ(CheckCovariance(asym), "covariance is not symmetric");
  Eigen::MatrixXd indefinite = Eigen::MatrixXd::Identity(2, 2);
  indefinite(0, 1) = indefinite(1, 0) = 2.0;  // eigenvalues 3 and -1
  EXPECT_NE(CheckCovariance(indefinite).find("not positive semi-definite"), std::string::npos);
  Eigen::MatrixXd nan = Eigen::MatrixXd::Identity(6, 6);
  nan(3, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(CheckCovariance(nan), "covariance has NaN or infinite entries");
}

class ValidateEditTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = tmp_ / "session";
    SyntheticSessionOptions options;
    options.num_views = 3;
    options.width = 96;
    options.height = 72;
    WriteSyntheticSession(MakeSyntheticSession(options), dir_);
    session_file_ = (dir_ / kSessionFileName).string();
    ann_file_ = (dir_ / kAnnotationsFileName).string();
    const ValidationReport r = ValidateSession(dir_, Quiet());
    ASSERT_TRUE(r.valid() && r.warnings.empty()) << Describe(r);
  }

  template <typename Edit>
  void EditJson(const std::string& file, Edit edit) {
    Json j = ReadJsonFile(file);
    edit(j);
    WriteJsonFile(file, j);
  }

  // Exactly one error, at this file, item and field, whose message holds `text`.
  void ExpectOneError(const ValidationReport& r, const std::string& file, const std::string& item,
                      const std::string& field, const std::string& text) {
    ASSERT_EQ(r.errors.size(), 1u) << Describe(r);
    const Issue& e = r.errors[0];
    EXPECT_EQ(e.file, file) << Describe(r);
    EXPECT_EQ(e.item, item) << Describe(r);
    EXPECT_EQ(e.field, field) << Describe(r);
    EXPECT_NE(e.message.find(text), std::string::npos) << Describe(r);
  }

  test_support::TempDir temp_{"seereach-validate"};
  const fs::path tmp_ = temp_.path();
  fs::path dir_;
  std::string session_file_, ann_file_;
};

TEST_F(ValidateEditTest, SyntaxStopsBeforeSchema) {
  AtomicWriteFile(session_file_, "{\"format\": ");
  ExpectOneError(ValidateSession(dir_, Quiet()), session_file_, "", "", "invalid JSON");
}

TEST_F(ValidateEditTest, SchemaErrorsAreAllReportedAndStopContentChecks) {
  EditJson(session_file_, [](Json& j) {
    j["cameras"][0]["fx"] = "300";
    j["views"][2]["camera_id"] = 50;  // a content problem, hidden by the schema stage
    j["views"][1]["timestamp_s"] = "late";
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  ASSERT_EQ(r.errors.size(), 2u) << Describe(r);
  EXPECT_EQ(r.errors[0].field, "/cameras/0/fx");
  EXPECT_EQ(r.errors[1].field, "/views/1/timestamp_s");
  EXPECT_EQ(r.num_images_checked, 0);
}

TEST_F(ValidateEditTest, QuaternionSlightlyOffIsAWarning) {
  EditJson(session_file_, [](Json& j) {
    for (Json& c : j["views"][1]["world_from_cam"]["rotation_wxyz"]) c = c.get<double>() * (1 + 1e-4);
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  EXPECT_TRUE(r.valid()) << Describe(r);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0].field, "/views/1/world_from_cam/rotation_wxyz");
  EXPECT_EQ(r.warnings[0].item, "view 2");
}

TEST_F(ValidateEditTest, PrincipalPointOutsideImageIsAWarning) {
  EditJson(session_file_, [](Json& j) { j["cameras"][0]["cx"] = 500.0; });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  EXPECT_TRUE(r.valid()) << Describe(r);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0].field, "/cameras/0/cx");
}

TEST_F(ValidateEditTest, IndefiniteCovariance) {
  EditJson(session_file_, [](Json& j) {
    Json m = Json::array();
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) m.push_back(r == c ? 1e-4 : (r + c == 1 ? 2e-4 : 0.0));
    j["views"][2]["pose_covariance"] = {{"matrix_6x6", m}};
  });
  ExpectOneError(ValidateSession(dir_, Quiet()), session_file_, "view 3", "/views/2/pose_covariance",
                 "not positive semi-definite");
}

TEST_F(ValidateEditTest, MissingImage) {
  const Json j = ReadJsonFile(session_file_);
  fs::remove(dir_ / j["views"][1]["image"].get<std::string>());
  ExpectOneError(ValidateSession(dir_, Quiet()), session_file_, "view 2", "/views/1/image", "does not exist");
}

TEST_F(ValidateEditTest, UndecodableImageNamesTheImageFile) {
  const Json j = ReadJsonFile(session_file_);
  const fs::path image = dir_ / j["views"][0]["image"].get<std::string>();
  AtomicWriteFile(image, "not a png at all");
  ExpectOneError(ValidateSession(dir_, Quiet()), image.string(), "view 1", "/views/0/image", "cannot be decoded");
}

TEST_F(ValidateEditTest, WrongImageSize) {
  const Json j = ReadJsonFile(session_file_);
  const fs::path image = dir_ / j["views"][2]["image"].get<std::string>();
  WriteImageAtomic(image, cv::Mat(72, 95, CV_8UC3, cv::Scalar(10, 20, 30)));
  ExpectOneError(ValidateSession(dir_, Quiet()), image.string(), "view 3", "/views/2/image",
                 "image is 95x72 but camera 1 is 96x72");
}

TEST_F(ValidateEditTest, DepthKinds) {
  const Json j = ReadJsonFile(session_file_);
  const fs::path depth = dir_ / j["views"][1]["depth"].get<std::string>();
  WriteImageAtomic(depth, cv::Mat(72, 96, CV_8UC1, cv::Scalar(7)));
  ExpectOneError(ValidateSession(dir_, Quiet()), depth.string(), "view 2", "/views/1/depth",
                 "1 channel(s) of 8-bit data");
  WriteImageAtomic(depth, cv::Mat(72, 96, CV_16UC3, cv::Scalar(700, 700, 700)));
  ExpectOneError(ValidateSession(dir_, Quiet()), depth.string(), "view 2", "/views/1/depth",
                 "3 channel(s) of 16-bit data");
  WriteImageAtomic(depth, cv::Mat(71, 96, CV_16UC1, cv::Scalar(700)));
  ExpectOneError(ValidateSession(dir_, Quiet()), depth.string(), "view 2", "/views/1/depth", "depth map is 96x71");
  fs::remove(depth);
  ExpectOneError(ValidateSession(dir_, Quiet()), session_file_, "view 2", "/views/1/depth", "does not exist");
}

TEST_F(ValidateEditTest, NoFilesSkipsDecoding) {
  const Json j = ReadJsonFile(session_file_);
  fs::remove(dir_ / j["views"][1]["image"].get<std::string>());
  ValidateOptions options = Quiet();
  options.check_files = false;
  const ValidationReport r = ValidateSession(dir_, options);
  EXPECT_TRUE(r.valid()) << Describe(r);
  EXPECT_EQ(r.num_images_checked, 0);
  EXPECT_EQ(r.num_depth_checked, 0);
}

TEST_F(ValidateEditTest, KeypointOutOfBoundsOnlyWhenLabelled) {
  EditJson(ann_file_, [](Json& a) {
    a["annotations"][1]["keypoints"][3] = 96.0;  // x of keypoint 1, just outside (>= w - 0.5)
    a["annotations"][1]["keypoints"][5] = 2;
    a["annotations"][2]["keypoints"][0] = -50.0;  // outside but not labelled: allowed
    a["annotations"][2]["keypoints"][2] = 0;
  });
  const Json a = ReadJsonFile(ann_file_);
  const std::string item = "annotation " + std::to_string(a["annotations"][1]["id"].get<int64_t>());
  ExpectOneError(ValidateSession(dir_, Quiet()), ann_file_, item, "/annotations/1/keypoints/3",
                 "keypoint 1 at (96.000000");
}

TEST_F(ValidateEditTest, DuplicateInstanceInOneView) {
  EditJson(ann_file_, [](Json& a) {
    // Find two annotations of one view and one category and give them one instance.
    for (size_t i = 0; i < a["annotations"].size(); ++i) {
      for (size_t k = i + 1; k < a["annotations"].size(); ++k) {
        Json& x = a["annotations"][i];
        Json& y = a["annotations"][k];
        if (x["image_id"] == y["image_id"] && x["category_id"] == y["category_id"]) {
          y["instance_id"] = x["instance_id"];
          return;
        }
      }
    }
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  ASSERT_EQ(r.errors.size(), 1u) << Describe(r);
  EXPECT_EQ(r.errors[0].file, ann_file_);
  EXPECT_NE(r.errors[0].field.find("/instance_id"), std::string::npos);
  EXPECT_NE(r.errors[0].message.find("appears twice"), std::string::npos);
}

TEST_F(ValidateEditTest, CocoImagesMustBeViews) {
  EditJson(ann_file_, [](Json& a) {
    a["images"][0]["id"] = 777;
    a["images"][1]["file_name"] = "images/other.png";
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  ASSERT_EQ(r.errors.size(), 2u) << Describe(r);
  EXPECT_EQ(r.errors[0].field, "/images/0/id");
  EXPECT_EQ(r.errors[0].item, "image 777");
  EXPECT_EQ(r.errors[1].field, "/images/1/file_name");
}

TEST_F(ValidateEditTest, LeafKeypointNamesAreChecked) {
  EditJson(ann_file_, [](Json& a) {
    for (Json& c : a["categories"])
      if (c["name"] == "leaf") c["keypoints"][2] = "stem";
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  ASSERT_EQ(r.errors.size(), 1u) << Describe(r);
  EXPECT_EQ(r.errors[0].item, "category leaf");
  EXPECT_NE(r.errors[0].message.find("keypoint 2 must be 'base'"), std::string::npos);
}

TEST_F(ValidateEditTest, UnusedCategoryIsAWarning) {
  EditJson(ann_file_, [](Json& a) {
    a["categories"].push_back({{"id", 9}, {"name", "trunk"}, {"keypoints", Json::array()}});
  });
  const ValidationReport r = ValidateSession(dir_, Quiet());
  EXPECT_TRUE(r.valid()) << Describe(r);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_EQ(r.warnings[0].item, "category 9");
}

TEST_F(ValidateEditTest, MissingGroundTruthFile) {
  EditJson(session_file_, [](Json& j) { j["ground_truth"] = "ground_truth.json"; });
  ExpectOneError(ValidateSession(dir_, Quiet()), session_file_, "", "/ground_truth", "does not exist");
}

TEST_F(ValidateEditTest, ReportsEverythingInTheSameOrderForAnyThreadCount) {
  const Json j = ReadJsonFile(session_file_);
  fs::remove(dir_ / j["views"][0]["image"].get<std::string>());
  AtomicWriteFile(dir_ / j["views"][1]["depth"].get<std::string>(), "junk");
  AtomicWriteFile(dir_ / j["views"][2]["image"].get<std::string>(), "junk");
  EditJson(session_file_, [](Json& s) {
    s["views"][2]["pose_covariance"] = {{"matrix_6x6", Json(std::vector<double>(36, -1.0))}};
  });
  const ValidationReport one = ValidateSession(dir_, Quiet(1));
  const ValidationReport four = ValidateSession(dir_, Quiet(4));
  ASSERT_EQ(one.errors.size(), 4u) << Describe(one);
  ASSERT_EQ(four.errors.size(), one.errors.size());
  for (size_t i = 0; i < one.errors.size(); ++i) {
    EXPECT_EQ(one.errors[i].ToString(), four.errors[i].ToString());
  }
  // Content before files; files in view order.
  EXPECT_EQ(one.errors[0].field, "/views/2/pose_covariance");
  EXPECT_EQ(one.errors[1].field, "/views/0/image");
  EXPECT_EQ(one.errors[2].field, "/views/1/depth");
  EXPECT_EQ(one.errors[3].field, "/views/2/image");
}

TEST(ValidationReport, SummaryCountsEverything) {
  ValidationReport r;
  r.num_cameras = 1;
  r.num_views = 2;
  r.num_annotations = 3;
  r.num_images_checked = 2;
  r.num_depth_checked = 1;
  EXPECT_EQ(r.Summary(),
            "valid: 1 cameras, 2 views, 3 annotations; 2 images and 1 depth maps decoded; 0 errors, 0 warnings");
  r.errors.push_back(Issue{"f", "", "", "m"});
  EXPECT_EQ(r.Summary().substr(0, 9), "INVALID: ");
}

}  // namespace
}  // namespace seereach
