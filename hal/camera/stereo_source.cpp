#include "hal/camera/stereo_source.hpp"

#include "hal/camera/dataset_source.hpp"
#include "hal/camera/live_sources.hpp"
#include "hal/camera/shm_ring.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <vector>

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

namespace {

// A source URI taken apart: scheme, the rest, and (v4l2) the devices and calibration file.
struct SourceUri {
  std::string scheme, rest;
  std::vector<std::string> devices;  // v4l2
  std::string calibration;           // v4l2: ?calib= or SourceOptions::calibration_path
};

SourceUri split_uri(const std::string& uri, const SourceOptions& options) {
  const auto colon = uri.find(':');
  if (colon == std::string::npos)
    throw CameraError("camera '" + uri +
                      "': expected kitti:DIR, euroc:DIR, v4l2:DEV[,DEV2] or shm:NAME");
  SourceUri u;
  u.scheme = uri.substr(0, colon);
  u.rest = uri.substr(colon + 1);
  if (options.pool_slots == 0) throw CameraError(uri + ": the frame pool needs at least one slot");
  if (u.scheme == "kitti" || u.scheme == "euroc") {
    if (u.rest.empty()) throw CameraError(uri + ": " + u.scheme + ":DIR needs a directory");
  } else if (u.scheme == "shm") {
    if (const ShmSpec spec = parse_shm_spec(u.rest); !spec.error.empty())
      throw CameraError(uri + ": " + spec.error);
  } else if (u.scheme == "v4l2") {
    u.calibration = options.calibration_path;
    if (auto q = u.rest.find("?calib="); q != std::string::npos) {
      u.calibration = u.rest.substr(q + 7);
      u.rest = u.rest.substr(0, q);
    }
    std::size_t start = 0;
    while (start <= u.rest.size()) {
      std::size_t comma = u.rest.find(',', start);
      if (comma == std::string::npos) comma = u.rest.size();
      if (comma > start) u.devices.push_back(u.rest.substr(start, comma - start));
      start = comma + 1;
    }
    if (u.devices.empty() || u.devices.size() > 2)
      throw CameraError(uri + ": expected v4l2:/dev/videoN or v4l2:/dev/videoN,/dev/videoM");
    if (u.calibration.empty())
      throw CameraError(uri + ": a v4l2 source needs a calibration file (?calib=FILE)");
  } else {
    throw CameraError("camera '" + uri + "': unknown source '" + u.scheme +
                      "' (kitti, euroc, v4l2 or shm)");
  }
  return u;
}

}  // namespace

void parse_stereo_source(std::string_view uri, const SourceOptions& options) {
  split_uri(std::string(uri), options);
}

void check_stereo_source(std::string_view uri_view, const SourceOptions& options) {
  const std::string uri(uri_view);
  const SourceUri u = split_uri(uri, options);
  if (u.scheme == "kitti") {
    read_kitti_layout(u.rest);
  } else if (u.scheme == "euroc") {
    read_euroc_layout(u.rest);
  } else if (u.scheme == "v4l2") {
    for (const std::string& d : u.devices) {
      struct stat st {};
      if (::stat(d.c_str(), &st) != 0)
        throw CameraError(uri + ": " + d + ": " + std::strerror(errno));
      if (!S_ISCHR(st.st_mode)) throw CameraError(uri + ": " + d + " is not a video device");
    }
    load_stereo_rig_yaml(u.calibration);
  }
  // shm: the ring is the writer's to create; it is checked (owner, mode, header) when opened.
}

std::unique_ptr<StereoSource> open_stereo_source(std::string_view uri_view,
                                                 const SourceOptions& options) {
  const std::string uri(uri_view);
  const SourceUri u = split_uri(uri, options);
  if (u.scheme == "kitti")
    return std::make_unique<DatasetStereoSource>(uri, read_kitti_layout(u.rest), options);
  if (u.scheme == "euroc")
    return std::make_unique<DatasetStereoSource>(uri, read_euroc_layout(u.rest), options);
  if (u.scheme == "shm") return open_shm_source(uri, u.rest, options);
  std::string devices = u.devices[0];
  if (u.devices.size() > 1) devices += "," + u.devices[1];
  return open_v4l2_source(uri, devices, u.calibration, options);
}

}  // namespace relazy::hal::camera
