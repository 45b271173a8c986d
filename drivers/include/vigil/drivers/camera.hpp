#pragma once
// Camera: one interface, several backends (V4L2 through OpenCV videoio, file
// replay, simulation). Backends are chosen by configuration, never #ifdef.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers {

struct CameraFrame {
  cv::Mat image;                     // raw camera image (BGR or grey), owned by the camera
  rtos::TimeNs capture_time_ns = 0;  // on the injected clock
  std::uint64_t sequence = 0;        // increments by one per delivered frame
};

enum class GrabStatus { kOk, kNoFrame, kEndOfStream, kFailed };

class Camera {
 public:
  virtual ~Camera() = default;
  // Fills `frame` with the next image. The image buffer is reused between
  // calls where the backend can do so.
  virtual GrabStatus grab(CameraFrame& frame) = 0;
  virtual std::string describe() const = 0;
};

// Replays the images of a folder (or an explicit list) in name order,
// stamping them with the injected clock. Decodes all images when opened, so
// grab() does no file I/O.
class ImageReplayCamera final : public Camera {
 public:
  static Expected<ImageReplayCamera> open(const std::vector<std::filesystem::path>& files,
                                          const rtos::Clock& clock, bool loop = false);
  static Expected<ImageReplayCamera> openFolder(const std::filesystem::path& folder, const rtos::Clock& clock,
                                                bool loop = false);
  GrabStatus grab(CameraFrame& frame) override;
  std::string describe() const override;
  std::size_t size() const { return images_.size(); }

 private:
  ImageReplayCamera(std::vector<cv::Mat> images, std::string description, const rtos::Clock& clock, bool loop)
      : images_(std::move(images)), description_(std::move(description)), clock_(&clock), loop_(loop) {}
  std::vector<cv::Mat> images_;
  std::string description_;
  const rtos::Clock* clock_;
  bool loop_;
  std::size_t next_ = 0;
  std::uint64_t sequence_ = 0;
};

}  // namespace vigil::drivers
