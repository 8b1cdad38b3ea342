add_library(seereach_labeling
  criterion.cc
  leaf_shape.cc
  disk_raycast.cc
  calibration.cc
  svg.cc
  audit.cc
  belief.cc
  belief_io.cc
  soft_label.cc
  sample_plan.cc)
target_link_libraries(seereach_labeling PUBLIC seereach_core seereach_io seereach_reconstruction Eigen3::Eigen PRIVATE OpenSSL::Crypto)
# Audit crops (PNG encoding) stay private to audit.cc; OpenCV is found at the top level.
target_link_libraries(seereach_labeling PRIVATE ${OpenCV_LIBS})
target_sources(seereach_labeling PRIVATE cvat_review.cc)
