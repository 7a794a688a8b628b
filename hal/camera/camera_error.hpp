#pragma once
// CameraError: thrown when a stereo source is opened (missing file, mismatched pair, bad
// calibration). The message names the file (and line or key) at fault. Reading frames never
// throws: StereoSource::read() returns a status.
#include <stdexcept>
#include <string>

namespace relazy::hal::camera {

class CameraError : public std::runtime_error {
 public:
  explicit CameraError(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace relazy::hal::camera
