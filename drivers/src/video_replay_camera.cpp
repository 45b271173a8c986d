#include "vigil/drivers/video_replay_camera.hpp"

#include <algorithm>
#include <cmath>
#include <system_error>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

namespace vigil::drivers {

namespace fs = std::filesystem;

namespace {

bool isImage(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp";
}

// FFmpeg (Debian's OpenCV is built with it: every container and codec a
// recording is likely to use), then OpenCV's own MJPEG .avi reader. Not
// CAP_ANY: it would go on to GStreamer, whose plugin registry start-up
// probes USB devices and leaks (LeakSanitizer in the dev preset) and
// which reads no recording that FFmpeg cannot.
bool openVideo(cv::VideoCapture& cap, const fs::path& path) {
  return cap.open(path.string(), cv::CAP_FFMPEG) || cap.open(path.string(), cv::CAP_OPENCV_MJPEG);
}

}  // namespace

Expected<void> validate(const VideoReplayParams& p) {
  const std::string who = "video replay " + p.path.string();
  if (p.path.empty()) return makeError("video replay: video is empty (a video file or a folder of images)");
  std::error_code ec;
  if (!fs::exists(p.path, ec)) return makeError(who + ": video: no such file or folder");
  if (!std::isfinite(p.rate_fps) || p.rate_fps < 0.0 || p.rate_fps > 1000.0)
    return makeError(who + ": rate must be 0 (the file's own) or up to 1000 fps");
  if (fs::is_directory(p.path, ec) && p.rate_fps <= 0.0)
    return makeError(who + ": rate: a folder of images has no recorded rate; give rate > 0");
  if (auto ok = validate(p.capture); !ok) return makeError(who + ": " + ok.error().message);
  return {};
}

struct VideoReplaySource::Impl {
  cv::VideoCapture capture;
};

VideoReplaySource::VideoReplaySource(VideoReplayParams params, const rtos::Clock& clock)
    : params_(std::move(params)), clock_(&clock), impl_(std::make_unique<Impl>()) {}

VideoReplaySource::~VideoReplaySource() {
  close();
}

std::string VideoReplaySource::describe() const {
  return description_.empty() ? "video replay " + params_.path.string() : description_;
}

Expected<void> VideoReplaySource::open(std::vector<std::string>& /*mismatches*/) {
  const std::string who = "video replay " + params_.path.string();
  index_ = 0;
  total_ = 0;
  t0_ = -1;
  pass_offset_ns_ = 0;
  last_media_ns_ = 0;
  std::error_code ec;
  if (fs::is_directory(params_.path, ec)) {
    images_.clear();
    for (const auto& entry : fs::directory_iterator(params_.path, ec))
      if (isImage(entry.path())) images_.push_back(entry.path());
    if (ec) return makeError(who + ": open: cannot list the folder: " + ec.message());
    std::sort(images_.begin(), images_.end());
    if (images_.empty()) return makeError(who + ": open: no .png/.jpg/.jpeg/.bmp images in the folder");
    const cv::Mat first = cv::imread(images_.front().string(), cv::IMREAD_COLOR);
    if (first.empty()) return makeError(who + ": open: cannot read image " + images_.front().string());
    size_ = first.size();
    frame_period_ns_ = static_cast<rtos::TimeNs>(1e9 / params_.rate_fps);
    description_ = who + " (" + std::to_string(images_.size()) + " images, " + std::to_string(size_.width) +
                   "x" + std::to_string(size_.height) + ", " + std::to_string(params_.rate_fps) + " fps" +
                   (params_.loop ? ", loop)" : ")");
    return {};
  }
  cv::VideoCapture& cap = impl_->capture;
  if (!openVideo(cap, params_.path))
    return makeError(who +
                     ": open: OpenCV cannot read it as a video (neither its FFmpeg backend nor its "
                     "own MJPEG reader)");
  size_ = {static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH)),
           static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT))};
  const double file_fps = cap.get(cv::CAP_PROP_FPS);
  const double fps = params_.rate_fps > 0.0 ? params_.rate_fps : file_fps;
  if (!(fps > 0.0)) {
    cap.release();
    return makeError(who + ": rate: the file gives no frame rate; give rate > 0");
  }
  frame_period_ns_ = static_cast<rtos::TimeNs>(1e9 / fps);
  description_ = who + " (" + cap.getBackendName() + ", " + std::to_string(size_.width) + "x" +
                 std::to_string(size_.height) + ", " +
                 (params_.rate_fps > 0.0 ? std::to_string(fps) + " fps" : "recorded timing") +
                 (params_.loop ? ", loop)" : ")");
  return {};
}

void VideoReplaySource::close() {
  if (impl_ != nullptr) impl_->capture.release();
}

bool VideoReplaySource::readNext(cv::Mat& into, rtos::TimeNs& media_ns) {
  if (!images_.empty()) {
    if (index_ >= images_.size()) return false;
    // imread allocates its result; the copy keeps the slot's buffer (the
    // capture thread's, never the control task's).
    const cv::Mat img = cv::imread(images_[index_].string(), cv::IMREAD_COLOR);
    if (img.empty() || img.size() != size_) return false;
    img.copyTo(into);
    media_ns = static_cast<rtos::TimeNs>(index_) * frame_period_ns_;
    ++index_;
    return true;
  }
  cv::VideoCapture& cap = impl_->capture;
  if (!cap.read(into) || into.empty()) return false;
  if (params_.rate_fps > 0.0) {
    media_ns = static_cast<rtos::TimeNs>(index_) * frame_period_ns_;
  } else {
    // The presentation time of the frame just read (FFmpeg: its pts).
    media_ns = static_cast<rtos::TimeNs>(std::llround(cap.get(cv::CAP_PROP_POS_MSEC) * 1e6));
  }
  ++index_;
  return true;
}

bool VideoReplaySource::rewind() {
  pass_offset_ns_ += last_media_ns_ + frame_period_ns_;
  index_ = 0;
  last_media_ns_ = 0;
  if (!images_.empty()) return true;
  cv::VideoCapture& cap = impl_->capture;
  // Seeking to frame 0 is exact for intra-only codecs (MJPEG) and FFmpeg
  // seeks to the previous key frame otherwise; reopening is the fallback.
  if (cap.set(cv::CAP_PROP_POS_FRAMES, 0)) return true;
  cap.release();
  return openVideo(cap, params_.path);
}

SourceRead VideoReplaySource::read(cv::Mat& into, rtos::TimeNs& stamp_ns, const std::atomic<bool>& stop) {
  rtos::TimeNs media_ns = 0;
  if (!readNext(into, media_ns)) {
    // An unreadable image in the folder, or a pass without a single frame:
    // a broken recording, not its end.
    if (!images_.empty() && index_ < images_.size()) return SourceRead::kError;
    if (index_ == 0) return SourceRead::kError;
    if (!params_.loop) return SourceRead::kEnd;
    if (!rewind() || !readNext(into, media_ns)) return SourceRead::kError;
  }
  last_media_ns_ = media_ns;
  if (t0_ < 0) t0_ = clock_->now();
  ++total_;
  const rtos::TimeNs due = t0_ + pass_offset_ns_ + media_ns;
  if (!waitUntil(*clock_, due, stop)) return SourceRead::kStopped;
  stamp_ns = due;
  return SourceRead::kFrame;
}

Expected<std::unique_ptr<CaptureCamera>> openVideoReplayCamera(const VideoReplayParams& params,
                                                               const rtos::Clock& clock) {
  if (auto ok = validate(params); !ok) return ok.error();
  return CaptureCamera::open(std::make_unique<VideoReplaySource>(params, clock), params.capture, clock);
}

}  // namespace vigil::drivers
