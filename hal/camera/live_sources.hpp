#pragma once
// Factories of the live sources (used by open_stereo_source).
#include <memory>
#include <string>

#include "hal/camera/stereo_source.hpp"

namespace relazy::hal::camera {

std::unique_ptr<StereoSource> open_shm_source(const std::string& uri, const std::string& name,
                                              const SourceOptions& options);
std::unique_ptr<StereoSource> open_v4l2_source(const std::string& uri, const std::string& devices,
                                               const std::string& calibration_path,
                                               const SourceOptions& options);

}  // namespace relazy::hal::camera
