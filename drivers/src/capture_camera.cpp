#include "vigil/drivers/capture_camera.hpp"

#include <algorithm>
#include <chrono>
#include <system_error>
#include <thread>

namespace vigil::drivers {

const char* toString(CameraFailure kind) {
  switch (kind) {
    case CameraFailure::kStall:
      return "stall";
    case CameraFailure::kReadError:
      return "read_error";
    case CameraFailure::kOpenFailed:
      return "open_failed";
    case CameraFailure::kReconnect:
      return "reconnect";
    case CameraFailure::kFormatMismatch:
      return "format_mismatch";
    case CameraFailure::kCount:
      break;
  }
  return "?";
}

Expected<void> validate(const CaptureParams& p) {
  if (p.stall_timeout_ns < 10 * rtos::kNsPerMs || p.stall_timeout_ns > 60 * rtos::kNsPerS)
    return makeError("camera: stall_timeout_ms must be 10..60000 (got " +
                     std::to_string(p.stall_timeout_ns / rtos::kNsPerMs) + ")");
  if (p.reconnect_period_ns < 10 * rtos::kNsPerMs || p.reconnect_period_ns > 60 * rtos::kNsPerS)
    return makeError("camera: reconnect_ms must be 10..60000 (got " +
                     std::to_string(p.reconnect_period_ns / rtos::kNsPerMs) + ")");
  if (p.priority < 0 || p.priority > 99)
    return makeError("camera: capture thread priority must be 0..99 (got " + std::to_string(p.priority) +
                     ")");
  return {};
}

bool waitUntil(const rtos::Clock& clock, rtos::TimeNs deadline, const std::atomic<bool>& stop) {
  // Short real-time slices: on MonotonicClock the last slice ends within
  // the scheduler's wake-up latency of the deadline; on a ManualClock the
  // wait ends within 2 ms of the test advancing the time past it.
  constexpr rtos::TimeNs kSliceNs = 2 * rtos::kNsPerMs;
  for (;;) {
    if (stop.load(std::memory_order_acquire)) return false;
    const rtos::TimeNs now = clock.now();
    if (now >= deadline) return true;
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::min(deadline - now, kSliceNs)));
  }
}

CaptureCamera::CaptureCamera(std::unique_ptr<FrameSource> source, const CaptureParams& params,
                             const rtos::Clock& clock)
    : source_(std::move(source)), params_(params), clock_(&clock) {}

Expected<std::unique_ptr<CaptureCamera>> CaptureCamera::open(std::unique_ptr<FrameSource> source,
                                                             const CaptureParams& params,
                                                             const rtos::Clock& clock) {
  if (source == nullptr) return makeError("camera: no frame source");
  if (auto ok = validate(params); !ok) return makeError(source->describe() + ": " + ok.error().message);
  std::unique_ptr<CaptureCamera> cam(new CaptureCamera(std::move(source), params, clock));
  std::vector<std::string> mismatches;
  if (auto ok = cam->source_->open(mismatches); !ok) return ok.error();
  for (const auto& m : mismatches) {
    cam->count(CameraFailure::kFormatMismatch);
    cam->warnings_.push_back(m);
  }
  cam->description_ = cam->source_->describe();
  // Preallocate the three slots at the source's size so that even the first
  // frames do not allocate on either side (when the size is known up front).
  if (const cv::Size size = cam->source_->frameSize(); size.area() > 0)
    for (Slot& s : cam->slots_) s.image.create(size, CV_8UC3);
  cam->source_open_.store(true, std::memory_order_release);
  cam->opened_ns_.store(clock.now(), std::memory_order_release);

  cam->thread_ = std::make_unique<rtos::RtTask>(rtos::RtTaskConfig{params.thread_name, params.priority, {}});
  try {
    const rtos::RtTaskStatus& st = cam->thread_->start([raw = cam.get()] { raw->run(); });
    if (!st.message.empty()) cam->warnings_.push_back(cam->description_ + ": " + st.message);
  } catch (const std::system_error& e) {
    cam->source_->close();
    return makeError(cam->description_ + ": cannot start the capture thread: " + e.what());
  }
  return cam;
}

CaptureCamera::~CaptureCamera() {
  close();
}

void CaptureCamera::close() {
  const std::lock_guard<std::mutex> lock(close_mutex_);
  if (thread_ == nullptr) return;
  stop_.store(true, std::memory_order_release);
  source_->interrupt();
  thread_->join();
  thread_.reset();
  source_->close();
  source_open_.store(false, std::memory_order_release);
}

// Capture thread: read, publish, and on a read error close and reopen the
// source every reconnect_period until it is back.
void CaptureCamera::run() {
  rtos::TimeNs next_attempt_ns = 0;
  std::vector<std::string> mismatches;  // capture thread only; allocates on a reopen, never per frame
  while (!stop_.load(std::memory_order_acquire)) {
    if (!source_open_.load(std::memory_order_relaxed)) {
      if (!waitUntil(*clock_, next_attempt_ns, stop_)) break;
      mismatches.clear();
      if (auto ok = source_->open(mismatches); !ok) {
        count(CameraFailure::kOpenFailed);
        next_attempt_ns = clock_->now() + params_.reconnect_period_ns;
        continue;
      }
      // Open before counted: whoever sees the count sees the camera back.
      source_open_.store(true, std::memory_order_release);
      for (std::size_t i = 0; i < mismatches.size(); ++i) count(CameraFailure::kFormatMismatch);
      count(CameraFailure::kReconnect);
      continue;
    }
    Slot& slot = slots_[back_];
    const SourceRead r = source_->read(slot.image, slot.stamp_ns, stop_);
    if (r == SourceRead::kFrame && !slot.image.empty()) {
      publish(slot.stamp_ns);
      continue;
    }
    if (r == SourceRead::kStopped) break;
    if (r == SourceRead::kEnd) {
      ended_.store(true, std::memory_order_release);
      break;
    }
    // kError (or an empty image, which OpenCV's read() gives for a dead
    // device): the device is gone or broken. Close it so that it can come
    // back under the same path, and retry after the reconnect period.
    source_open_.store(false, std::memory_order_release);  // before the count, as above
    source_->close();
    count(CameraFailure::kReadError);
    next_attempt_ns = clock_->now() + params_.reconnect_period_ns;
  }
}

void CaptureCamera::publish(rtos::TimeNs stamp_ns) {
  // Release: the image bytes and the stamp are visible to the grab() that
  // acquires this slot. The slot we get back is one grab() has finished with.
  const std::uint32_t previous = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
  if ((previous & kFresh) != 0) dropped_.fetch_add(1, std::memory_order_relaxed);
  back_ = previous & kIndexMask;
  captured_.fetch_add(1, std::memory_order_relaxed);
  last_frame_ns_.store(stamp_ns, std::memory_order_release);
}

void CaptureCamera::updateStall(rtos::TimeNs now_ns) const {
  const rtos::TimeNs last = last_frame_ns_.load(std::memory_order_acquire);
  const rtos::TimeNs reference = last >= 0 ? last : opened_ns_.load(std::memory_order_acquire);
  const bool stalled =
      !ended_.load(std::memory_order_acquire) && now_ns - reference > params_.stall_timeout_ns;
  if (stalled) {
    if (!stalled_.exchange(true, std::memory_order_acq_rel)) count(CameraFailure::kStall);
  } else {
    stalled_.store(false, std::memory_order_release);
  }
}

GrabStatus CaptureCamera::grab(CameraFrame& frame) {
  updateStall(clock_->now());
  // `ended` first: once it is seen, the last frame's publish is visible too,
  // so a frame published just before the end is never mistaken for the end.
  const bool ended = ended_.load(std::memory_order_acquire);
  if ((middle_.load(std::memory_order_acquire) & kFresh) != 0) {
    const std::uint32_t previous = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = previous & kIndexMask;
    const Slot& slot = slots_[front_];
    slot.image.copyTo(frame.image);  // reuses frame.image's buffer at the same size
    frame.capture_time_ns = slot.stamp_ns;
    frame.sequence = sequence_++;
    delivered_.fetch_add(1, std::memory_order_relaxed);
    return GrabStatus::kOk;
  }
  if (ended) return GrabStatus::kEndOfStream;
  // The device is away (closed after a read error, reopening): say so at
  // once rather than look like a frame that is merely late.
  return source_open_.load(std::memory_order_acquire) ? GrabStatus::kNoFrame : GrabStatus::kFailed;
}

CameraHealth CaptureCamera::health() const {
  updateStall(clock_->now());
  CameraHealth h;
  for (std::size_t i = 0; i < kCameraFailureKinds; ++i)
    h.failures[i] = failures_[i].load(std::memory_order_acquire);
  h.frames_captured = captured_.load(std::memory_order_relaxed);
  h.frames_delivered = delivered_.load(std::memory_order_relaxed);
  h.frames_dropped = dropped_.load(std::memory_order_relaxed);
  h.last_frame_ns = last_frame_ns_.load(std::memory_order_acquire);
  h.end_of_stream = ended_.load(std::memory_order_acquire);
  if (!h.end_of_stream && !source_open_.load(std::memory_order_acquire))
    h.level = HealthLevel::kFailed;
  else if (stalled_.load(std::memory_order_acquire))
    h.level = HealthLevel::kDegraded;
  return h;
}

std::string CaptureCamera::describe() const {
  return description_;
}

}  // namespace vigil::drivers
