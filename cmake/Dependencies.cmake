# Every external package seereach builds against, found once, from the
# top-level CMakeLists.txt, before any folder is added: the folders only
# link the targets found here. All come from Debian 12 packages
# (scripts/install-deps installs them).

# Everywhere (core's public interface).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(Threads REQUIRED)
# JSON Schema validation (core/json.cc). Header-only; Debian's
# libvalijson-dev ships a config file with an INTERFACE target `valijson`.
find_package(valijson REQUIRED CONFIG)

# core/: the COLMAP database (SQLite) and CVAT XML (libxml2) importers.
find_package(SQLite3 REQUIRED)
find_package(LibXml2 REQUIRED)

# reconstruction/: bundle adjustment (Ceres), depth fusion (PCL, OctoMap).
find_package(Ceres REQUIRED)
find_package(PCL 1.13 REQUIRED COMPONENTS common filters sample_consensus segmentation)
find_package(octomap REQUIRED)

# labeling/ and pipeline/: SHA-256 (OpenSSL libcrypto).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

# sim/: ray casting (Embree 3) and mesh loading (Assimp).
find_package(embree 3 REQUIRED)
find_package(assimp REQUIRED)

# dataset/: HDF5's C library.
find_package(HDF5 REQUIRED COMPONENTS C)

# pipeline/: the `seereach` command line (CLI11) and PIPELINE.yaml (yaml-cpp).
find_package(CLI11 REQUIRED)
find_package(yaml-cpp REQUIRED)

# trainer/ and policy_export/: libtorch (CPU). GLOBAL because its imported
# targets are linked from several folders (trainer, policy_export, tests).
# The edge runtime in policy/ needs nothing beyond Eigen.
if(SEEREACH_TORCH)
  find_package(Torch REQUIRED GLOBAL)
endif()

# Tests and benchmarks.
if(SEEREACH_BUILD_TESTS)
  find_package(GTest REQUIRED)
  # Debian's own python3 (with python3-h5py) for the dataset's h5py test,
  # whatever python3 comes first on PATH.
  find_program(SEEREACH_DEBIAN_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
endif()
if(SEEREACH_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# policy_export/: the ONNX writer (Debian's libonnx-dev; its config defines
# ONNX_ML, so only onnx-ml.pb.h is needed) and OpenCV's DNN module, which
# runs the exported graphs in the parity test and `policy bench --onnx`.
# ONNX's config links protobuf::libprotobuf without finding it (libtorch's
# config does, when it is there).
find_package(Protobuf REQUIRED)
find_package(ONNX REQUIRED CONFIG)
if(NOT TARGET opencv_dnn)
  message(FATAL_ERROR "OpenCV's dnn module (libopencv-dnn-dev) is required by policy_export")
endif()
