# The ONNX writer (libonnx) and the OpenCV-DNN runner of the exported graphs:
# they read the runtime's native model file, not a trainer checkpoint, so
# they do not link libtorch (`seereach policy bench --onnx` runs them in the
# libtorch-free `seereach`); policy/ stays Eigen-only.
add_library(seereach_policy_onnx onnx_export.cc opencv_dnn_policy.cc)
seereach_set_layer(seereach_policy_onnx policy_export)
target_link_libraries(seereach_policy_onnx PUBLIC seereach_core seereach_policy PRIVATE fmt::fmt onnx opencv_dnn)
# Export of trainer checkpoints for the edge runtime (includes the trainer's
# policy_model.h, so it links libtorch itself; the runtime in policy/ does not).
if(SEEREACH_TORCH)
  add_library(seereach_policy_export export_model.cc)
  target_link_libraries(seereach_policy_export PUBLIC seereach_core seereach_policy_onnx
                        PRIVATE seereach_trainer torch fmt::fmt)
endif()
