#pragma once
// The simulated camera: a Camera backend that renders the frame at grab time
// from whatever the world says the robot sees now (the world renderer at the
// base's true pose). Chosen by configuration like any other backend.
#include <functional>
#include <string>
#include <utility>

#include "vigil/drivers/camera.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers::sim {

class SimCamera final : public Camera {
 public:
  // Renders the raw image for time `now_ns` into `image` (reused between calls).
  using RenderFn = std::function<void(rtos::TimeNs now_ns, cv::Mat& image)>;

  SimCamera(RenderFn render, const rtos::Clock& clock, std::string description)
      : render_(std::move(render)), clock_(&clock), description_(std::move(description)) {}

  GrabStatus grab(CameraFrame& frame) override {
    if (silent_) return GrabStatus::kNoFrame;
    frame.capture_time_ns = clock_->now();
    render_(frame.capture_time_ns, frame.image);
    frame.sequence = ++sequence_;
    return GrabStatus::kOk;
  }
  std::string describe() const override { return description_; }

  // Fault injection: a silent camera delivers no frames (a stalled USB
  // webcam), for the safety tests.
  void setSilent(bool silent) { silent_ = silent; }

 private:
  RenderFn render_;
  const rtos::Clock* clock_;
  std::string description_;
  std::uint64_t sequence_ = 0;
  bool silent_ = false;
};

}  // namespace vigil::drivers::sim
