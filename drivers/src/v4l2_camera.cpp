#include "vigil/drivers/v4l2_camera.hpp"

#include <cmath>
#include <filesystem>
#include <system_error>

#include <opencv2/videoio.hpp>

namespace vigil::drivers {

namespace {

std::string fourccText(int code) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((code >> (8 * i)) & 0xff);
    s[static_cast<std::size_t>(i)] = (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  return s;
}

std::string number(double v) {
  std::string s = std::to_string(v);
  s.erase(s.find_last_not_of('0') + 1);
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s;
}

}  // namespace

Expected<void> validate(const V4l2CameraParams& p) {
  if (p.device.empty())
    return makeError("v4l2 camera: device is empty (a /dev/videoN or /dev/v4l/by-id/... path)");
  if (p.fourcc != "MJPG" && p.fourcc != "YUYV")
    return makeError("v4l2 camera " + p.device + ": fourcc must be \"MJPG\" or \"YUYV\" (got \"" + p.fourcc +
                     "\")");
  if (p.width < 16 || p.width > 8192)
    return makeError("v4l2 camera " + p.device + ": width must be 16..8192 (got " + std::to_string(p.width) +
                     ")");
  if (p.height < 16 || p.height > 8192)
    return makeError("v4l2 camera " + p.device + ": height must be 16..8192 (got " +
                     std::to_string(p.height) + ")");
  if (!std::isfinite(p.fps) || p.fps < 1.0 || p.fps > 240.0)
    return makeError("v4l2 camera " + p.device + ": fps must be 1..240 (got " + number(p.fps) + ")");
  if (auto ok = validate(p.capture); !ok) return makeError("v4l2 " + p.device + ": " + ok.error().message);
  return {};
}

struct V4l2Source::Impl {
  cv::VideoCapture capture;
};

V4l2Source::V4l2Source(V4l2CameraParams params, const rtos::Clock& clock)
    : params_(std::move(params)), clock_(&clock), impl_(std::make_unique<Impl>()) {}

V4l2Source::~V4l2Source() {
  close();
}

std::string V4l2Source::describe() const {
  return "v4l2 " + params_.device + " " + params_.fourcc + " " + std::to_string(params_.width) + "x" +
         std::to_string(params_.height) + " @ " + number(params_.fps) + " fps";
}

Expected<void> V4l2Source::open(std::vector<std::string>& mismatches) {
  const std::string who = "v4l2 camera " + params_.device;
  std::error_code ec;
  // A clear line for the common case (unplugged, wrong index) before OpenCV
  // says only that it failed.
  if (!std::filesystem::exists(params_.device, ec))
    return makeError(who + ": open: no such device file (unplugged, or another /dev/videoN?)");
  cv::VideoCapture& cap = impl_->capture;
  if (!cap.open(params_.device, cv::CAP_V4L2))
    return makeError(who +
                     ": open: OpenCV's V4L2 backend cannot open it (not a capture device, busy, "
                     "or no permission: is the user in group 'video'?)");
  // The format first: the sizes and rates a camera offers depend on it.
  const std::string& f = params_.fourcc;
  cap.set(cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc(f[0], f[1], f[2], f[3]));
  cap.set(cv::CAP_PROP_FRAME_WIDTH, params_.width);
  cap.set(cv::CAP_PROP_FRAME_HEIGHT, params_.height);
  cap.set(cv::CAP_PROP_FPS, params_.fps);
  // One driver buffer where the backend honours it: read() then returns the
  // newest frame rather than the oldest of a queue (latency, not throughput).
  cap.set(cv::CAP_PROP_BUFFERSIZE, 1);

  const int got_w = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
  const int got_h = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  if (got_w != params_.width || got_h != params_.height) {
    cap.release();
    return makeError(who + ": format: asked " + std::to_string(params_.width) + "x" +
                     std::to_string(params_.height) + " " + f + ", the device gives " +
                     std::to_string(got_w) + "x" + std::to_string(got_h) + " (list its modes: v4l2-ctl -d " +
                     params_.device + " --list-formats-ext)");
  }
  const int got_fourcc = static_cast<int>(cap.get(cv::CAP_PROP_FOURCC));
  if (fourccText(got_fourcc) != f)
    mismatches.push_back(who + ": pixel format: asked " + f + ", the device gives " + fourccText(got_fourcc));
  const double got_fps = cap.get(cv::CAP_PROP_FPS);
  if (got_fps > 0.0 && std::abs(got_fps - params_.fps) > 0.5)
    mismatches.push_back(who + ": rate: asked " + number(params_.fps) + " fps, the device gives " +
                         number(got_fps) + " fps");
  return {};
}

void V4l2Source::close() {
  if (impl_ != nullptr) impl_->capture.release();
}

SourceRead V4l2Source::read(cv::Mat& into, rtos::TimeNs& stamp_ns, const std::atomic<bool>& stop) {
  // Blocks in select() until the driver has a buffer; a vanished device
  // fails at once (ENODEV), a silent one after the select() timeout
  // (OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT, 10 s by default).
  const bool ok = impl_->capture.read(into);
  if (stop.load(std::memory_order_acquire)) return SourceRead::kStopped;
  if (!ok || into.empty()) return SourceRead::kError;
  stamp_ns = clock_->now();  // why not the buffer timestamp: see the header
  return SourceRead::kFrame;
}

Expected<std::unique_ptr<CaptureCamera>> openV4l2Camera(const V4l2CameraParams& params,
                                                        const rtos::Clock& clock) {
  if (auto ok = validate(params); !ok) return ok.error();
  return CaptureCamera::open(std::make_unique<V4l2Source>(params, clock), params.capture, clock);
}

}  // namespace vigil::drivers
