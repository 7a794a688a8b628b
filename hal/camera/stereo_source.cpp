#include "hal/camera/stereo_source.hpp"

#include "hal/camera/dataset_source.hpp"
#include "hal/camera/live_sources.hpp"

namespace relazy::hal::camera {

const char* to_string(ReadStatus s) {
  switch (s) {
    case ReadStatus::ok:
      return "ok";
    case ReadStatus::end_of_stream:
      return "end of stream";
    case ReadStatus::no_free_slot:
      return "no free frame slot";
    case ReadStatus::timeout:
      return "timeout";
    case ReadStatus::error:
      return "error";
  }
  return "error";
}

std::unique_ptr<StereoSource> open_stereo_source(std::string_view uri_view,
                                                 const SourceOptions& options) {
  const std::string uri(uri_view);
  const auto colon = uri.find(':');
  if (colon == std::string::npos)
    throw CameraError("camera '" + uri +
                      "': expected kitti:DIR, euroc:DIR, v4l2:DEV[,DEV2] or shm:NAME");
  const std::string scheme = uri.substr(0, colon);
  std::string rest = uri.substr(colon + 1);
  if (options.pool_slots == 0) throw CameraError(uri + ": the frame pool needs at least one slot");
  if (scheme == "kitti")
    return std::make_unique<DatasetStereoSource>(uri, read_kitti_layout(rest), options);
  if (scheme == "euroc")
    return std::make_unique<DatasetStereoSource>(uri, read_euroc_layout(rest), options);
  if (scheme == "shm") return open_shm_source(uri, rest, options);
  if (scheme == "v4l2") {
    std::string calib = options.calibration_path;
    if (auto q = rest.find("?calib="); q != std::string::npos) {
      calib = rest.substr(q + 7);
      rest = rest.substr(0, q);
    }
    return open_v4l2_source(uri, rest, calib, options);
  }
  throw CameraError("camera '" + uri + "': unknown source '" + scheme +
                    "' (kitti, euroc, v4l2 or shm)");
}

}  // namespace relazy::hal::camera
