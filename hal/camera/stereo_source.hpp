#pragma once
// StereoSource: time-stamped rectified left/right grayscale image pairs, written into a FramePool.
//
// Sources, chosen by URI (open_stereo_source):
//   kitti:DIR    KITTI odometry layout: image_0/ + image_1/ (or image_l/ + image_r/), calib.txt
//   with
//                P0/P1 (labelled "P0: ..." as in KITTI, or two bare rows of 12 numbers), optional
//                times.txt (seconds, one per frame; 10 Hz from 0 when absent). Already rectified.
//   euroc:DIR    EuRoC MAV layout: DIR/mav0/cam{0,1}/{data.csv,sensor.yaml,data/*.png}; pinhole +
//                radial-tangential, rectified here (maps computed once, cv::remap into the pool).
//                DIR may also be the mav0 folder itself.
//   v4l2:DEV[,DEV2][?calib=FILE]
//                one side-by-side stereo device (left half = left camera) or two devices, through
//                OpenCV's V4L2 backend; the calibration file (relazy YAML, stereo_calibration.hpp)
//                comes from ?calib= or SourceOptions::calibration_path.
//   shm:NAME[?owner=UID]
//                the shared-memory frame ring written by another process (shm_ring.hpp); the
//                calibration travels in the ring header. The ring must belong to UID (default:
//                relazy's own effective uid) and be writable by nobody else.
//
// Inputs: the URI and SourceOptions. Outputs: calibration() (the rectified pinhole pair) and, per
// read(), a msg::StereoFrame naming the pool slot that holds the pair.
// Failure modes: opening throws CameraError naming the file at fault; read() never throws and
// returns a ReadStatus (last_error() says why on ReadStatus::error).
// Allocation: after the first frame, read() of kitti:/euroc:/shm: PNG data makes no heap
// allocation (PNG decoded by libpng into the pool through a fixed arena); non-PNG dataset images
// fall back to cv::imread, which allocates.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "hal/camera/camera_error.hpp"
#include "hal/camera/frame_pool.hpp"
#include "hal/camera/stereo_calibration.hpp"
#include "src/msg/stereo_frame.hpp"

namespace relazy::hal::camera {

enum class ReadStatus : std::uint8_t {
  ok = 0,
  end_of_stream,  // a recorded source has no more frames
  no_free_slot,   // the consumer holds every pool slot (release() them)
  timeout,        // a live source produced nothing within SourceOptions::timeout_s
  error,          // see last_error()
};
const char* to_string(ReadStatus s);

struct SourceOptions {
  std::uint16_t pool_slots = 4;
  std::string calibration_path;  // v4l2: when the URI has no ?calib=
  double timeout_s = 1.0;        // live sources (v4l2, shm): how long read() waits
  // Recorded sources: sleep so frames come at their recorded rate (false: as fast as read).
  bool realtime_playback = false;
};

class StereoSource {
 public:
  virtual ~StereoSource() = default;

  virtual const StereoCalibration& calibration() const = 0;
  virtual FramePool& pool() = 0;
  // Blocks until the next pair sits in a pool slot (owned by the caller until pool().release()).
  virtual ReadStatus read(msg::StereoFrame& frame) = 0;
  virtual const char* last_error() const = 0;
  // Number of frames of a recorded source; -1 for a live one.
  virtual std::int64_t frame_count() const { return -1; }
  // Frames the source skipped (live: overrun by the writer; recorded: unpaired images).
  virtual std::uint64_t frames_dropped() const { return 0; }
  virtual const std::string& uri() const = 0;
};

// Opens a source by URI (see above). Throws CameraError.
std::unique_ptr<StereoSource> open_stereo_source(std::string_view uri,
                                                 const SourceOptions& options = {});
// Reads the URI as open_stereo_source() does, touching nothing: throws CameraError when it does
// not parse (unknown scheme, no directory, a v4l2 source without a calibration file, a bad
// shm:NAME[?owner=UID]).
void parse_stereo_source(std::string_view uri, const SourceOptions& options = {});
// parse_stereo_source(), then what open_stereo_source() would find on this machine short of
// opening a device: the dataset layout read, the v4l2 devices present, the calibration file
// loaded. A shm: ring is not looked for (its writer may start later). Throws CameraError.
void check_stereo_source(std::string_view uri, const SourceOptions& options = {});

}  // namespace relazy::hal::camera
