#pragma once
// The capture-thread machinery shared by the camera backends that read a
// blocking source (V4L2 through OpenCV videoio, a video file or image folder
// replayed at its rate): one class, CaptureCamera, parameterised by a
// FrameSource that knows how to open, read and close its device.
//
// Why a thread: cv::VideoCapture::read() blocks until the device delivers a
// frame (one frame period, or the V4L2 select() timeout when the camera goes
// silent, 10 s by default). The control task calls grab() every period and
// the safety task stops the robot when no frame came for 200 ms, so the
// blocking read runs on the camera's own thread and grab() only takes what is
// there: a frame when a new one was captured, kNoFrame at once otherwise.
//
// Hand-over: three preallocated cv::Mat slots used as a triple buffer (the
// scheme of rtos::LatestBuffer, which needs trivially copyable values): the
// capture thread reads into its back slot and swaps it into the middle with
// one atomic exchange; grab() swaps the middle with its front slot when it is
// fresh and copies the front slot into the caller's frame (copyTo reuses the
// caller's buffer when the size matches). The slots' buffers are reused:
// after the first three frames no frame allocates on the control task's side
// and the capture thread's read() writes into memory it already has. A frame
// nobody took before the next one is overwritten (counted as dropped): the
// control loop wants the latest image, not a queue.
//
// Faults, all counted in CameraHealth:
//   stall: no new frame for stall_timeout on the injected clock. Detected by
//     grab()/health() (the capture thread is the one stuck in read()); the
//     level is kDegraded while it lasts, one count per onset.
//   read error: read() failed (device unplugged: ENODEV; V4L2 select()
//     timeout; a corrupt file). The thread closes the source and reopens it
//     every reconnect_period until it opens again (kFailed meanwhile); every
//     failed attempt counts kOpenFailed, the success counts kReconnect.
//   format mismatch: counted by the source at open when the device gave
//     another pixel format or rate than asked (see V4l2Camera).
#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/drivers/base.hpp"
#include "vigil/drivers/camera.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"
#include "vigil/rtos/rt_task.hpp"

namespace vigil::drivers {

enum class CameraFailure : std::uint8_t {
  kStall,           // no frame for stall_timeout (counted on each onset)
  kReadError,       // read() failed: device gone, select() timeout, corrupt data
  kOpenFailed,      // a reopen attempt failed (the device is still away)
  kReconnect,       // the source was reopened after a read error
  kFormatMismatch,  // the device runs another pixel format / rate than configured
  kCount
};
constexpr std::size_t kCameraFailureKinds = static_cast<std::size_t>(CameraFailure::kCount);
const char* toString(CameraFailure kind);

struct CameraHealth {
  HealthLevel level = HealthLevel::kOk;  // kDegraded: stalled; kFailed: source closed (reconnecting)
  std::array<std::uint32_t, kCameraFailureKinds> failures{};  // since open, by CameraFailure
  std::uint64_t frames_captured = 0;                          // read from the source
  std::uint64_t frames_delivered = 0;                         // handed out by grab()
  std::uint64_t frames_dropped = 0;  // overwritten before grab() took them (latest-frame semantics)
  rtos::TimeNs last_frame_ns = -1;   // capture time of the newest frame; -1: none yet
  bool end_of_stream = false;        // a replay without loop has played its last frame
  std::uint32_t count(CameraFailure kind) const { return failures[static_cast<std::size_t>(kind)]; }
};
static_assert(std::is_trivially_copyable_v<CameraHealth>);

// What a source's read() did.
enum class SourceRead : std::uint8_t {
  kFrame,    // `into` holds a new image stamped `stamp_ns`
  kEnd,      // the stream is over (a replay without loop): no reconnect
  kError,    // the read failed: the machinery closes and reopens the source
  kStopped,  // the capture thread was asked to stop while the source waited
};

// A blocking frame source, driven by the capture thread only (never by the
// control task). Implementations: the V4L2 device, the video/image replay
// (v4l2_camera.hpp, video_replay_camera.hpp), the tests' scripted source.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Opens (or reopens) the device. The error names the device and the step.
  // Each line added to `mismatches` is a non-fatal format mismatch (the
  // device runs another pixel format or rate than asked): logged by the
  // caller, counted as kFormatMismatch.
  virtual Expected<void> open(std::vector<std::string>& mismatches) = 0;
  virtual void close() = 0;
  // Blocks until the next frame; writes into `into` (whose buffer is reused
  // when the size matches) and stamps it on the injected clock. Waits that
  // are the source's own (a replay's pacing) must poll `stop`.
  virtual SourceRead read(cv::Mat& into, rtos::TimeNs& stamp_ns, const std::atomic<bool>& stop) = 0;
  // Makes a read() that is blocked return soon (kStopped or kError); called
  // from another thread at close. Default: nothing (the read returns at its
  // own timeout: V4L2's select() timeout).
  virtual void interrupt() {}
  // "v4l2 /dev/video0 MJPG 640x480 @ 30 fps", for describe() and errors.
  virtual std::string describe() const = 0;
  // The image size the source delivers, for preallocating the slots; 0x0
  // when unknown before the first frame.
  virtual cv::Size frameSize() const { return {}; }
};

struct CaptureParams {
  rtos::TimeNs stall_timeout_ns = 200 * rtos::kNsPerMs;     // no frame for this long: kDegraded + kStall
  rtos::TimeNs reconnect_period_ns = 500 * rtos::kNsPerMs;  // between reopen attempts after a read error
  std::string thread_name = "vigil-camera";                 // at most 15 characters are kept
  int priority = 0;  // SCHED_FIFO priority of the capture thread; 0: SCHED_OTHER
};
Expected<void> validate(const CaptureParams& params);

// Waits on the capture thread until `clock` reaches `deadline`, in real-time
// sleeps of at most 2 ms, returning false as soon as `stop` is set. Unlike
// clock.sleepUntil() it never moves a ManualClock: in tests and lockstep
// simulation time is the test's to advance, and a replay waits for it.
bool waitUntil(const rtos::Clock& clock, rtos::TimeNs deadline, const std::atomic<bool>& stop);

class CaptureCamera final : public Camera {
 public:
  // Opens the source (a failure here is an error, not a reconnect: a
  // misconfigured device must be seen at start) and starts the capture
  // thread. `clock` must outlive the camera.
  static Expected<std::unique_ptr<CaptureCamera>> open(std::unique_ptr<FrameSource> source,
                                                       const CaptureParams& params, const rtos::Clock& clock);
  ~CaptureCamera() override;  // close()
  CaptureCamera(const CaptureCamera&) = delete;
  CaptureCamera& operator=(const CaptureCamera&) = delete;

  // Control task: never blocks (two atomic operations and, when a frame is
  // there, a copy into frame.image) and never allocates once frame.image has
  // the source's size. kOk: a frame newer than the last one returned;
  // kNoFrame: nothing new yet; kFailed: the device is away (closed after a
  // read error, being reopened); kEndOfStream: a replay without loop
  // delivered its last frame.
  GrabStatus grab(CameraFrame& frame) override;
  std::string describe() const override;

  // Any thread. Also updates the stall state (counts an onset).
  CameraHealth health() const;
  // Lines for the log from open(): the source's format mismatches and a
  // refused SCHED_FIFO priority. Reopens after a read error only count their
  // mismatches (the list is not written once the thread runs).
  const std::vector<std::string>& warnings() const { return warnings_; }
  // Stops the capture thread (interrupting the source's read where it can)
  // and closes the source. Idempotent.
  void close();

 private:
  CaptureCamera(std::unique_ptr<FrameSource> source, const CaptureParams& params, const rtos::Clock& clock);
  void run();
  void publish(rtos::TimeNs stamp_ns);
  void updateStall(rtos::TimeNs now_ns) const;
  void count(CameraFailure kind) const {
    failures_[static_cast<std::size_t>(kind)].fetch_add(1, std::memory_order_release);
  }

  std::unique_ptr<FrameSource> source_;
  CaptureParams params_;
  const rtos::Clock* clock_;
  std::string description_;
  std::vector<std::string> warnings_;

  // The triple buffer: slot indices 0..2; middle_ holds the shared one with
  // kFresh set when the capture thread put a frame there grab() has not taken.
  static constexpr std::uint32_t kIndexMask = 0x3;
  static constexpr std::uint32_t kFresh = 0x4;
  struct Slot {
    cv::Mat image;
    rtos::TimeNs stamp_ns = 0;
  };
  std::array<Slot, 3> slots_;
  std::atomic<std::uint32_t> middle_{1};
  std::uint32_t back_ = 0;   // capture thread's
  std::uint32_t front_ = 2;  // grab()'s
  std::uint64_t sequence_ = 0;

  // Shared state for health(), all atomics (health() may be called from any task).
  mutable std::array<std::atomic<std::uint32_t>, kCameraFailureKinds> failures_{};
  std::atomic<std::uint64_t> captured_{0};
  std::atomic<std::uint64_t> delivered_{0};
  std::atomic<std::uint64_t> dropped_{0};
  std::atomic<rtos::TimeNs> last_frame_ns_{-1};
  std::atomic<rtos::TimeNs> opened_ns_{0};  // stall reference before the first frame
  std::atomic<bool> source_open_{false};
  std::atomic<bool> ended_{false};
  mutable std::atomic<bool> stalled_{false};
  std::atomic<bool> stop_{false};
  std::mutex close_mutex_;  // close() from two threads at once

  std::unique_ptr<rtos::RtTask> thread_;  // last: joined before the members it uses go
};

}  // namespace vigil::drivers
