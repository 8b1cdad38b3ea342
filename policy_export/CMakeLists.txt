# Export of trainer checkpoints for the edge runtime (includes the trainer's
# policy_model.h, so it links libtorch itself; the runtime in policy/ does not).
# The ONNX writer (libonnx) and the OpenCV-DNN runner of the exported graphs
# live here too, so policy/ stays Eigen-only.
add_library(seereach_policy_export export_model.cc onnx_export.cc opencv_dnn_policy.cc)
target_link_libraries(seereach_policy_export PUBLIC seereach_core PRIVATE seereach_policy seereach_trainer torch fmt::fmt
                      onnx opencv_dnn)
