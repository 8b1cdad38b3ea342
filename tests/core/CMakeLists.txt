# Tests of core/ (one seereach_add_test block per test binary).

seereach_add_test(colmap_io_test SOURCES colmap_io_test.cc LIBS seereach_core)
seereach_add_test(coco_io_test SOURCES coco_io_test.cc LIBS seereach_core)

seereach_add_test(json_test SOURCES json_test.cc LIBS seereach_core)
seereach_add_test(rng_test SOURCES rng_test.cc LIBS seereach_core)
seereach_add_test(parallel_test SOURCES parallel_test.cc LIBS seereach_core)
seereach_add_test(atomic_file_test SOURCES atomic_file_test.cc LIBS seereach_core)
seereach_add_test(session_test SOURCES session_test.cc LIBS seereach_core)
seereach_add_test(validate_test SOURCES validate_test.cc LIBS seereach_core)

seereach_add_test(colmap_database_test SOURCES colmap_database_test.cc LIBS seereach_core SQLite::SQLite3)
seereach_add_test(colmap_binary_test SOURCES colmap_binary_test.cc
                  LIBS seereach_core seereach_test_subprocess ${OpenCV_LIBS})
seereach_add_test(cvat_io_test SOURCES cvat_io_test.cc LIBS seereach_core)
seereach_add_test(label_studio_io_test SOURCES label_studio_io_test.cc LIBS seereach_core)
seereach_add_test(camera_model_test SOURCES camera_model_test.cc LIBS seereach_core)
seereach_add_test(ros2_import_test SOURCES ros2_import_test.cc LIBS seereach_core SQLite::SQLite3 ${OpenCV_LIBS})
seereach_add_test(cvat_review_test SOURCES cvat_review_test.cc LIBS seereach_labeling)
