// `seereach export colmap --database`: the SQLite database read back with
// sqlite3 directly (not through the writer's code) and checked against the
// session: cameras, images, keypoints in keypoint-map order, matches exactly
// the pairs of views that share an (instance, keypoint), and essential
// matrices that the exact synthetic projections satisfy. Plus the
// points3D.txt / points3D.bin readers.

#include "io/colmap_io.h"

#include <cstring>
#include <map>
#include <set>
#include <tuple>

#include <gtest/gtest.h>
#include <sqlite3.h>

#include "core/atomic_file.h"
#include "core/synthetic.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;
using Identity = std::tuple<std::optional<ObjectCategory>, int64_t, std::string>;

class Db {
 public:
  explicit Db(const fs::path& file) {
    EXPECT_EQ(sqlite3_open_v2(file.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  }
  ~Db() { sqlite3_close(db_); }
  int64_t Count(const std::string& table) {
    int64_t n = -1;
    Query("SELECT COUNT(*) FROM " + table, [&](sqlite3_stmt* s) { n = sqlite3_column_int64(s, 0); });
    return n;
  }
  template <typename F>
  void Query(const std::string& sql, F on_row) {
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sqlite3_errmsg(db_);
    while (sqlite3_step(stmt) == SQLITE_ROW) on_row(stmt);
    sqlite3_finalize(stmt);
  }

 private:
  sqlite3* db_ = nullptr;
};

template <typename T>
std::vector<T> Blob(sqlite3_stmt* s, int column) {
  const int bytes = sqlite3_column_bytes(s, column);
  std::vector<T> out(bytes / sizeof(T));
  if (bytes > 0) std::memcpy(out.data(), sqlite3_column_blob(s, column), bytes);
  return out;
}

struct Exported {
  Session session;
  fs::path dir;
};

Exported Export(const TempDir& tmp, const SyntheticSessionOptions& so) {
  WriteSyntheticSession(MakeSyntheticSession(so), tmp.path() / "session");
  ColmapExportOptions eo;
  eo.session_dir = tmp.path() / "session";
  eo.output_dir = tmp.path() / "colmap";
  eo.write_database = true;
  const ColmapExportSummary summary = ExportColmapModel(eo);
  EXPECT_TRUE(summary.database.has_value());
  return Exported{LoadSession(eo.session_dir), eo.output_dir};
}

SyntheticSessionOptions SmallSession() {
  SyntheticSessionOptions so;
  so.num_views = 5;
  so.num_bunches = 2;
  so.leaves_per_bunch = 1;
  so.width = 160;
  so.height = 120;
  so.camera_model = CameraModelType::kPinhole;
  so.with_depth = false;
  so.seed = 3;
  return so;
}

TEST(ColmapDatabase, RoundTripMatchesTheSession) {
  TempDir tmp("seereach-colmapdb");
  const Exported e = Export(tmp, SmallSession());
  const Session& session = e.session;
  ASSERT_TRUE(fs::exists(e.dir / "database.db"));
  ASSERT_TRUE(fs::exists(e.dir / "keypoint_map.json"));
  Db db(e.dir / "database.db");

  // Cameras: PINHOLE (model 1), principal point shifted to COLMAP's convention.
  ASSERT_EQ(db.Count("cameras"), static_cast<int64_t>(session.cameras.size()));
  db.Query("SELECT camera_id, model, width, height, params, prior_focal_length FROM cameras", [&](sqlite3_stmt* s) {
    const Camera* cam = nullptr;
    for (const Camera& c : session.cameras)
      if (c.id == sqlite3_column_int64(s, 0)) cam = &c;
    ASSERT_NE(cam, nullptr);
    EXPECT_EQ(sqlite3_column_int(s, 1), 1);
    EXPECT_EQ(sqlite3_column_int(s, 2), cam->width);
    EXPECT_EQ(sqlite3_column_int(s, 3), cam->height);
    EXPECT_EQ(Blob<double>(s, 4), (std::vector<double>{cam->fx, cam->fy, cam->cx + 0.5, cam->cy + 0.5}));
    EXPECT_EQ(sqlite3_column_int(s, 5), 1);
  });

  // Images: ids are the view ids, names relative to images/.
  ASSERT_EQ(db.Count("images"), static_cast<int64_t>(session.views.size()));
  db.Query("SELECT image_id, name, camera_id FROM images", [&](sqlite3_stmt* s) {
    const View* view = session.FindView(sqlite3_column_int64(s, 0));
    ASSERT_NE(view, nullptr);
    EXPECT_EQ("images/" + std::string(reinterpret_cast<const char*>(sqlite3_column_text(s, 1))), view->image);
    EXPECT_EQ(sqlite3_column_int64(s, 2), view->camera_id);
  });

  // Keypoints: per view the labelled keypoints, +0.5 px, and the map names
  // each one. Expected identities straight from the annotations.
  const ColmapKeypointMap map = ReadColmapKeypointMap(e.dir / "keypoint_map.json");
  EXPECT_EQ(map.session_id, session.session_id);
  std::map<int64_t, std::vector<Identity>> identity_of;  // image -> per POINT2D_IDX
  std::map<int64_t, std::vector<Eigen::Vector2d>> xy_of;
  for (const KeypointAnnotation& a : session.annotations->annotations) {
    const KeypointCategory* cat = session.annotations->FindCategory(a.category_id);
    for (size_t k = 0; k < a.keypoints.size(); ++k) {
      if (a.keypoints[k].visibility == 0) continue;
      identity_of[a.view_id].emplace_back(cat->object(), *a.instance_id, cat->keypoint_names[k]);
      xy_of[a.view_id].emplace_back(a.keypoints[k].x, a.keypoints[k].y);
    }
  }
  int64_t total_keypoints = 0;
  db.Query("SELECT image_id, rows, cols, data FROM keypoints", [&](sqlite3_stmt* s) {
    const int64_t image_id = sqlite3_column_int64(s, 0);
    const std::vector<Eigen::Vector2d>& expected = xy_of[image_id];
    ASSERT_EQ(sqlite3_column_int64(s, 1), static_cast<int64_t>(expected.size()));
    EXPECT_EQ(sqlite3_column_int64(s, 2), 2);
    const std::vector<float> data = Blob<float>(s, 3);
    ASSERT_EQ(data.size(), 2 * expected.size());
    for (size_t k = 0; k < expected.size(); ++k) {
      EXPECT_FLOAT_EQ(data[2 * k], static_cast<float>(expected[k].x() + 0.5));
      EXPECT_FLOAT_EQ(data[2 * k + 1], static_cast<float>(expected[k].y() + 0.5));
    }
    const ColmapKeypointMapImage* image = map.FindImage(image_id);
    ASSERT_NE(image, nullptr);
    ASSERT_EQ(image->keypoints.size(), expected.size());
    for (size_t k = 0; k < expected.size(); ++k) {
      const ColmapKeypointRef& ref = image->keypoints[k];
      EXPECT_EQ(Identity(ref.category, *ref.instance_id, ref.keypoint), identity_of[image_id][k]);
    }
    total_keypoints += static_cast<int64_t>(expected.size());
  });
  EXPECT_GT(total_keypoints, 0);

  // Matches: exactly the identities two views share, except the bunch rim
  // keypoints (silhouette points, not one 3D point).
  std::map<int64_t, std::set<std::pair<uint32_t, uint32_t>>> expected_pairs;
  for (const auto& [id1, ids1] : identity_of) {
    for (const auto& [id2, ids2] : identity_of) {
      if (id1 >= id2) continue;
      for (size_t a = 0; a < ids1.size(); ++a) {
        for (size_t b = 0; b < ids2.size(); ++b) {
          if (ids1[a] == ids2[b] && std::get<2>(ids1[a]).rfind("rim_", 0) != 0)
            expected_pairs[id1 * 2147483647 + id2].emplace(a, b);
        }
      }
    }
  }
  ASSERT_FALSE(expected_pairs.empty());
  std::map<int64_t, std::set<std::pair<uint32_t, uint32_t>>> found;
  db.Query("SELECT pair_id, rows, cols, data FROM matches", [&](sqlite3_stmt* s) {
    const std::vector<uint32_t> data = Blob<uint32_t>(s, 3);
    EXPECT_EQ(sqlite3_column_int64(s, 2), 2);
    EXPECT_EQ(static_cast<int64_t>(data.size()), 2 * sqlite3_column_int64(s, 1));
    auto& set = found[sqlite3_column_int64(s, 0)];
    for (size_t k = 0; k + 1 < data.size(); k += 2) set.emplace(data[k], data[k + 1]);
  });
  EXPECT_EQ(found, expected_pairs);

  // Geometries: same inliers, CALIBRATED, and x2^T E x1 = 0 for the exact
  // synthetic projections (normalised coordinates of the pinhole camera).
  int geometries = 0;
  db.Query("SELECT pair_id, data, config, E FROM two_view_geometries", [&](sqlite3_stmt* s) {
    ++geometries;
    const int64_t pair_id = sqlite3_column_int64(s, 0);
    const std::vector<uint32_t> data = Blob<uint32_t>(s, 1);
    std::set<std::pair<uint32_t, uint32_t>> inliers;
    for (size_t k = 0; k + 1 < data.size(); k += 2) inliers.emplace(data[k], data[k + 1]);
    EXPECT_EQ(inliers, expected_pairs[pair_id]);
    EXPECT_EQ(sqlite3_column_int(s, 2), 2);
    const std::vector<double> e_data = Blob<double>(s, 3);
    ASSERT_EQ(e_data.size(), 9u);
    const Eigen::Map<const Eigen::Matrix3d> essential(e_data.data());  // column-major
    const int64_t id1 = pair_id / 2147483647, id2 = pair_id % 2147483647;
    const Camera& cam = session.cameras[0];
    auto normalised = [&](const Eigen::Vector2d& px) {
      return Eigen::Vector3d((px.x() - cam.cx) / cam.fx, (px.y() - cam.cy) / cam.fy, 1.0);
    };
    for (const auto& [a, b] : inliers) {
      const double residual = normalised(xy_of[id2][b]).dot(essential * normalised(xy_of[id1][a]));
      EXPECT_NEAR(residual, 0.0, 1e-6);
    }
  });
  EXPECT_EQ(geometries, static_cast<int>(expected_pairs.size()));

  // sparse/: the same poses with empty POINTS2D lines, and no 3D points.
  const std::vector<ColmapImage> images = ReadColmapImagesText(e.dir / "sparse" / "images.txt");
  ASSERT_EQ(images.size(), session.views.size());
  for (const ColmapImage& image : images) {
    EXPECT_TRUE(image.points2d.empty());
    const View* view = session.FindView(image.id);
    ASSERT_NE(view, nullptr);
    EXPECT_LT((WorldFromCamFromColmap(image).translation - view->world_from_cam.translation).norm(), 1e-12);
  }
  EXPECT_TRUE(ReadColmapPoints3D(e.dir / "sparse").empty());
  EXPECT_TRUE(fs::exists(e.dir / "sparse" / "cameras.txt"));
}

TEST(ColmapDatabase, AnnotationsWithoutIdentityGetKeypointsButNoMatches) {
  TempDir tmp("seereach-colmapdb");
  SyntheticSessionOptions so = SmallSession();
  so.with_identity = false;
  const Exported e = Export(tmp, so);
  Db db(e.dir / "database.db");
  EXPECT_EQ(db.Count("images"), so.num_views);
  int64_t keypoints = 0;
  db.Query("SELECT SUM(rows) FROM keypoints", [&](sqlite3_stmt* s) { keypoints = sqlite3_column_int64(s, 0); });
  EXPECT_GT(keypoints, 0);
  EXPECT_EQ(db.Count("matches"), 0);
  EXPECT_EQ(db.Count("two_view_geometries"), 0);
  const ColmapKeypointMap map = ReadColmapKeypointMap(e.dir / "keypoint_map.json");
  for (const ColmapKeypointMapImage& image : map.images) {
    for (const ColmapKeypointRef& ref : image.keypoints) EXPECT_FALSE(ref.instance_id.has_value());
  }
}

TEST(ColmapDatabase, ExistingOutputIsNotReplacedWithoutOverwrite) {
  TempDir tmp("seereach-colmapdb");
  const Exported e = Export(tmp, SmallSession());
  ColmapExportOptions eo;
  eo.session_dir = tmp.path() / "session";
  eo.output_dir = e.dir;
  eo.write_database = true;
  EXPECT_THROW(ExportColmapModel(eo), UsageError);
  eo.overwrite = true;
  EXPECT_NO_THROW(ExportColmapModel(eo));
  EXPECT_TRUE(fs::exists(e.dir / "database.db"));
}

TEST(ColmapPoints3D, TextAndBinaryReadTheSamePoints) {
  TempDir tmp("seereach-colmapdb");
  fs::create_directories(tmp.path() / "txt");
  fs::create_directories(tmp.path() / "bin");
  AtomicWriteFile(tmp.path() / "txt" / "points3D.txt",
                  "# comment\n"
                  "7 0.5 -1.25 2 10 20 30 0.75 3 4 5 0\n"
                  "9 1 2 3 0 0 0 0.125 1 0\n");
  std::string bin;
  auto put = [&](const auto& v) { bin.append(reinterpret_cast<const char*>(&v), sizeof v); };
  put(uint64_t{2});
  put(uint64_t{7});
  for (double v : {0.5, -1.25, 2.0}) put(v);
  for (uint8_t c : {uint8_t{10}, uint8_t{20}, uint8_t{30}}) put(c);
  put(0.75);
  put(uint64_t{2});
  for (uint32_t v : {3u, 4u, 5u, 0u}) put(v);
  put(uint64_t{9});
  for (double v : {1.0, 2.0, 3.0}) put(v);
  for (uint8_t c : {uint8_t{0}, uint8_t{0}, uint8_t{0}}) put(c);
  put(0.125);
  put(uint64_t{1});
  for (uint32_t v : {1u, 0u}) put(v);
  AtomicWriteFile(tmp.path() / "bin" / "points3D.bin", bin);

  for (const char* sub : {"txt", "bin"}) {
    const std::vector<ColmapPoint3D> points = ReadColmapPoints3D(tmp.path() / sub);
    ASSERT_EQ(points.size(), 2u) << sub;
    EXPECT_EQ(points[0].id, 7);
    EXPECT_EQ(points[0].xyz, Eigen::Vector3d(0.5, -1.25, 2));
    EXPECT_EQ(points[0].error_px, 0.75);
    EXPECT_EQ(points[0].track, (std::vector<std::pair<int64_t, int>>{{3, 4}, {5, 0}}));
    EXPECT_EQ(points[1].id, 9);
    EXPECT_EQ(points[1].track, (std::vector<std::pair<int64_t, int>>{{1, 0}}));
  }
}

TEST(ColmapPoints3D, MalformedInputIsAnInputError) {
  TempDir tmp("seereach-colmapdb");
  AtomicWriteFile(tmp.path() / "points3D.txt", "1 0 0 0 0 0 0 0.5 3\n");  // odd track
  EXPECT_THROW(ReadColmapPoints3D(tmp.path()), InputError);
  AtomicWriteFile(tmp.path() / "points3D.txt", "1 0 nan 0 0 0 0 0.5 3 1\n");
  EXPECT_THROW(ReadColmapPoints3D(tmp.path()), InputError);
  fs::remove(tmp.path() / "points3D.txt");
  EXPECT_THROW(ReadColmapPoints3D(tmp.path()), InputError);                            // neither file
  AtomicWriteFile(tmp.path() / "points3D.bin", std::string("\x05\0\0\0\0\0\0\0", 8));  // count past the end
  EXPECT_THROW(ReadColmapPoints3D(tmp.path()), InputError);
}

}  // namespace
}  // namespace seereach
