# Tests of io/ (one seereach_add_test block per test binary).

seereach_add_test(colmap_io_test SOURCES colmap_io_test.cc LIBS seereach_io)
seereach_add_test(coco_io_test SOURCES coco_io_test.cc LIBS seereach_io)
seereach_add_test(colmap_database_test SOURCES colmap_database_test.cc LIBS seereach_io SQLite::SQLite3)
seereach_add_test(colmap_binary_test SOURCES colmap_binary_test.cc
                  LIBS seereach_io seereach_test_subprocess ${OpenCV_LIBS})
seereach_add_test(cvat_io_test SOURCES cvat_io_test.cc LIBS seereach_io)
seereach_add_test(label_studio_io_test SOURCES label_studio_io_test.cc LIBS seereach_io)
seereach_add_test(ros2_import_test SOURCES ros2_import_test.cc LIBS seereach_io SQLite::SQLite3 ${OpenCV_LIBS})
