# Tests of core/ (one seereach_add_test block per test binary).

seereach_add_test(colmap_io_test SOURCES colmap_io_test.cc LIBS seereach_reconstruction)
seereach_add_test(coco_io_test SOURCES coco_io_test.cc LIBS seereach_reconstruction)
