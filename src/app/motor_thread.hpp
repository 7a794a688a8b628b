#pragma once
// MotorThread: the "motor" thread of DESIGN.md section 3, 50 Hz by default.
//
// In:  frames from the drives' CanBus; the latest LocalizationEstimate (seqlock mailbox); in
//      manual mode the latest DriveCommand (mailbox) or the joystick's latest JoystickState
//      (mailbox, written by a JoystickThread: the motor thread never touches the device); the
//      dead-man's JoystickState (mailbox; may be the joystick's own); resume/stop/mode requests
//      from any thread (atomics).
// Out: CAN frames (Cia402Master: NMT/SDO/RPDO/SYNC/heartbeat); WheelOdometry per cycle into
//      an SPSC queue for the estimator; stats and latency histograms readable from any thread.
//
// One cycle: drain the bus into the master, push odometry (also into the tracker), take a new
// estimate if there is one, ask the tracker (repeat) or the manual command (teach; in repeat
// also while held at a stop and a stick is pushed with its dead-man button held) for (v,
// omega), let the SafetySupervisor ramp it down if anything is wrong, convert to wheel speeds,
// run the master, send its frames. Nothing in a cycle allocates, locks or throws; frames that
// cannot be sent are counted. cycle() is public so tests run it in lockstep on simulated time.
//
// Estimates are aged on this thread's clock, from the cycle the mailbox version changed; the
// writer's stamp is only checked: one outside [now - estimate_timeout, now] (from the future, or
// too old to carry forward) is refused and counted, and neither freezes nor feeds the tracker.
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <span>
#include <thread>

#include "control/drive/cia402_master.hpp"
#include "control/drive/skid_steer.hpp"
#include "control/path_tracker/path_tracker.hpp"
#include "control/safety/safety_supervisor.hpp"
#include "hal/can/can_bus.hpp"
#include "hal/joystick/joystick.hpp"
#include "src/app/mailbox.hpp"
#include "src/app/spsc_queue.hpp"
#include "src/msg/drive_command.hpp"
#include "src/msg/latency_histogram.hpp"
#include "src/msg/localization_estimate.hpp"
#include "src/msg/wheel_odometry.hpp"

namespace relazy::app {

inline constexpr unsigned kOdometryQueueCapacity = 256;
using OdometryQueue = SpscQueue<msg::WheelOdometry, kOdometryQueueCapacity>;

// The estimate hand-off. Mailbox<T> needs a trivially copyable T and Eigen matrices are not
// (formally), so the mailbox carries this plain image of a LocalizationEstimate; the
// localization thread writes with publish_estimate(), the motor thread reads with
// read_estimate(). t_mono is the capture time of the frame the estimate is for (the camera
// driver's stamp, carried through localization); t_published is when it went into the mailbox.
// Together they let the motor thread histogram the whole chain (capture -> CAN) and the mailbox.
struct EstimateMail {
  msg::MonoNs t_mono;
  msg::MonoNs t_published;
  std::uint32_t run_id;
  std::uint32_t vertex_index;
  double T_qm[16];  // column-major, as Eigen stores it
  double cov_T_qm[36];
  msg::LocalizationSource source;
  bool safe;
  std::uint8_t health;
};
using EstimateMailbox = Mailbox<EstimateMail>;
void publish_estimate(EstimateMailbox& box, const msg::LocalizationEstimate& e);
bool read_estimate(const EstimateMailbox& box, msg::LocalizationEstimate& out,
                   msg::MonoNs* t_published = nullptr);

enum class MotorMode : std::uint8_t { repeat = 0, manual };

struct MotorThreadConfig {
  control::Cia402MasterConfig master;
  control::PathTrackerConfig tracker;
  control::SafetyConfig safety;
  std::int64_t period_ns = 20'000'000;
  double max_wheel_mps = 1.5;
  hal::JoystickMapping joystick;  // manual driving (its dead-man button enables the sticks)
  hal::JoystickMapping deadman;   // the supervisor's dead-man (safety.deadman_*): its button
  // Bound on the ramp to zero at shutdown; the master's own phases (standstill, disable) are
  // then bounded by master.shutdown_timeout_ns each.
  std::int64_t shutdown_timeout_ns = 3'000'000'000;
  // CAN: this many failed sends in a row stop the robot (can-send-failed); at most
  // max_rx_frames per cycle are handled (the rest wait in the OS queue), and hitting that bound
  // flood_cycles cycles in a row stops it (can-flood).
  int max_send_failures = 10;
  int max_rx_frames = 64;
  int flood_cycles = 25;
  // A repeat starts only once vision or GNSS has matched (not-localized). Two baselines
  // (localization.method) cannot match standing at the start: vo_only has neither sensor, and
  // gnss_only's lazy GNSS term comes with keyframes, which come only with motion. Their robot is
  // placed at the path's start and told so, and that start is its localization: true drives it
  // on the prior from the start (σ and every other limit still stop it).
  bool start_prior_is_localization = false;
};

struct MotorThreadStats {
  std::atomic<std::uint64_t> cycles{0};
  std::atomic<std::uint64_t> overruns{0};           // a cycle started a whole period late
  std::atomic<std::uint64_t> estimates{0};          // new estimates taken
  std::atomic<std::uint64_t> estimates_invalid{0};  // refused: T_qm or covariance not finite
  // Refused: stamped in the future or older than estimate_timeout on the motor thread's clock.
  std::atomic<std::uint64_t> estimates_refused{0};
  std::atomic<std::uint64_t> frames_rx{0};
  std::atomic<std::uint64_t> frames_tx{0};
  std::atomic<std::uint64_t> tx_failures{0};
  std::atomic<std::uint64_t> rx_limited_cycles{0};  // cycles that hit max_rx_frames
  // Frames the acceptance filters dropped in the backend (UDP; the kernel's drop unseen), and
  // how many filters are installed (0: the bus refused them, every frame reaches the cycle).
  std::atomic<std::uint64_t> rx_filtered{0};
  std::atomic<std::uint32_t> rx_filters{0};
  std::atomic<std::uint64_t> odometry_dropped{0};
  std::atomic<std::uint32_t> stop_reasons{0};      // latched safety reasons
  std::atomic<std::uint64_t> manual_overrides{0};  // repeat: joystick took over while held
  std::atomic<bool> drives_enabled{false};
  std::atomic<bool> drive_fault{false};
  // Each resume request is decided once: resume_decisions counts the decisions, and
  // resume_refused holds the reasons that refused the latest one (0: it was accepted). The
  // reasons are stored before the count (release), so a reader that sees the count change
  // (acquire) reads this decision's reasons.
  std::atomic<std::uint64_t> resume_decisions{0};
  std::atomic<std::uint32_t> resume_refused{0};
};

// The acceptance filters of the motor thread's bus: the drives' node IDs, any function code
// (heartbeat, EMCY, TPDO, SDO answer; standard data frames only; error frames always pass).
// The robot's bus carries other nodes too (a BMS, an IMU, a babbling one): their frames never
// enter the motor loop's receive queue, so they cannot take its per-cycle bound
// (max_rx_frames) from the drives' feedback, nor delay it behind them. Returns the count.
std::size_t drive_acceptance_filters(const control::Cia402MasterConfig& m,
                                     std::span<hal::can::CanFilter> out);

class MotorThread {
 public:
  // `path` and the mailboxes must outlive the thread. manual, joystick and deadman are optional
  // (deadman may be the joystick's mailbox); without a deadman mailbox the dead-man reads as
  // released, which stops the robot only when config.safety.deadman_required.
  MotorThread(const MotorThreadConfig& config, hal::can::CanBus& bus,
              const control::TaughtPath& path, const EstimateMailbox& estimates,
              OdometryQueue& odometry_out, const Mailbox<msg::DriveCommand>* manual = nullptr,
              const Mailbox<hal::JoystickState>* joystick = nullptr,
              const Mailbox<hal::JoystickState>* deadman = nullptr);
  ~MotorThread();
  MotorThread(const MotorThread&) = delete;
  MotorThread& operator=(const MotorThread&) = delete;

  void start();  // the thread, on CLOCK_MONOTONIC absolute deadlines
  // Motors first: latches the `shutdown` stop reason, ramps the command to zero at
  // stop_decel, then runs the CANopen shutdown phases (standstill, disable, NMT stop) to
  // completion, all bounded (shutdown_bound_ns()); then the thread exits and is joined.
  void stop();

  void begin(msg::MonoNs now);  // starts the CANopen master (start() does this)
  void cycle(msg::MonoNs now);  // one iteration
  // The same orderly shutdown for lockstep callers: cycle() until shutdown_complete().
  void request_shutdown() { shutdown_.store(true, std::memory_order_release); }
  bool shutdown_complete() const { return master_.shutdown_complete(); }
  // Longest stop() waits: the ramp, both master phases, and a few periods.
  std::int64_t shutdown_bound_ns() const {
    return cfg_.shutdown_timeout_ns + 2 * cfg_.master.shutdown_timeout_ns + 4 * cfg_.period_ns;
  }

  // From any thread; applied at the next cycle.
  void request_resume() { resume_.store(true, std::memory_order_release); }
  void request_stop() { stop_.store(true, std::memory_order_release); }
  void set_mode(MotorMode m) { mode_.store(m, std::memory_order_release); }

  const MotorThreadStats& stats() const { return stats_; }
  // Latency histograms, recorded by the thread itself (start(); not in lockstep cycle() calls).
  const msg::LatencyHistogram& period_jitter() const { return jitter_; }  // |period - nominal|
  // Wake-up latency: the cycle's start - its absolute deadline (what cyclictest measures).
  const msg::LatencyHistogram& wakeup_latency() const { return wakeup_; }
  const msg::LatencyHistogram& cycle_time() const { return cycle_time_; }  // work per cycle
  // The estimate chain's last stages: estimate written into the mailbox -> taken by this thread;
  // taken -> the RPDO reflecting it handed to the bus; and end to end, the frame's capture (the
  // estimate's t_mono) -> that RPDO. Only estimates taken in a cycle that sent RPDOs.
  const msg::LatencyHistogram& mailbox_latency() const { return mailbox_; }
  const msg::LatencyHistogram& take_to_can() const { return take_to_can_; }
  const msg::LatencyHistogram& capture_to_can() const { return est_to_can_; }
  void print_stats(std::FILE* out) const;

  // Only while stopped or from the motor thread itself.
  const control::Cia402Master& master() const { return master_; }
  const control::PathTracker& tracker() const { return tracker_; }
  const control::SafetySupervisor& safety() const { return safety_; }
  const msg::DriveCommand& last_command() const { return last_cmd_; }

 private:
  void run();
  void flush();

  MotorThreadConfig cfg_;
  hal::can::CanBus& bus_;
  const EstimateMailbox& estimates_;
  OdometryQueue& odometry_out_;
  const Mailbox<msg::DriveCommand>* manual_;
  const Mailbox<hal::JoystickState>* joystick_;
  const Mailbox<hal::JoystickState>* deadman_;
  hal::JoystickState js_{}, deadman_state_{};  // the last copies read (released until one is)
  bool manual_override_ = false;  // repeat: the sticks drive while their dead-man is held
  control::Cia402Master master_;
  control::PathTracker tracker_;
  control::SafetySupervisor safety_;
  control::SkidSteerKinematics kin_;
  std::uint64_t est_version_ = 0;
  msg::LocalizationEstimate est_{};  // the newest accepted estimate
  bool have_est_ = false;
  bool est_invalid_ = false;  // the newest estimate offered was refused as not finite
  msg::MonoNs est_rx_ = 0;    // when the newest accepted estimate arrived (this thread's clock)
  bool localized_ = false;    // an accepted estimate came from vision and/or GNSS
  msg::DriveCommand last_cmd_{};
  msg::MonoNs last_cycle_ = 0;
  bool measure_latency_ = false;
  void decide_resume(msg::MonoNs now);
  // A resume that reset latched drive faults waits this long for the drives to re-enable; while
  // it waits, only the re-enabling drives' own reasons may be active (anything else refuses it
  // at once). A resume with no fault to reset is decided in the cycle it arrives.
  static constexpr std::int64_t kResumeWindowNs = 3'000'000'000;
  bool resume_pending_ = false;
  msg::MonoNs resume_until_ = 0;
  MotorThreadStats stats_;
  msg::LatencyHistogram jitter_, wakeup_, cycle_time_, est_to_can_, mailbox_, take_to_can_;
  std::atomic<bool> resume_{false}, stop_{false}, shutdown_{false};
  bool shutting_down_ = false;     // the shutdown reason is latched, the command ramps down
  bool master_shut_down_ = false;  // ... and then the master's phases were started
  msg::MonoNs ramp_deadline_ = 0;
  int tx_fail_streak_ = 0;  // failed sends since the last successful one
  int flood_streak_ = 0;    // consecutive cycles at the rx bound
  std::atomic<MotorMode> mode_{MotorMode::repeat};
  std::atomic<bool> run_{false};
  std::thread thread_;
};

}  // namespace relazy::app
