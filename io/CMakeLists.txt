# Importers and exporters of other tools' formats: COLMAP models and
# databases, COCO keypoints, CVAT and Label Studio exports, ROS 2 bags.
add_library(seereach_io
  colmap_io.cc
  coco_io.cc
  cvat_io.cc
  label_studio_io.cc
  ros2_bag.cc
  ros2_import.cc
)
target_link_libraries(seereach_io PUBLIC seereach_core PRIVATE SQLite::SQLite3 LibXml2::LibXml2 yaml-cpp)
