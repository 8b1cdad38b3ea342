#pragma once
// The camera models live in core/camera_model.h. This header remains only
// for the three files that still include it by its old path
// (labeling/audit.cc, labeling/belief.cc, sim/capture.cc); it goes when
// they include core/camera_model.h.
#include "core/camera_model.h"
