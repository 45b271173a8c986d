#include "vigil/app/camera_factory.hpp"

#include <cmath>

#include "vigil/drivers/capture_camera.hpp"

namespace vigil::app {

namespace {

drivers::CaptureParams captureParams(const CameraCaptureConfig& cc) {
  drivers::CaptureParams p;
  p.stall_timeout_ns = static_cast<rtos::TimeNs>(std::llround(cc.stall_timeout_ms * 1e6));
  p.reconnect_period_ns = static_cast<rtos::TimeNs>(std::llround(cc.reconnect_ms * 1e6));
  return p;
}

}  // namespace

drivers::V4l2CameraParams v4l2CameraParams(const RobotConfig& config) {
  const CameraCaptureConfig& cc = config.camera_capture;
  drivers::V4l2CameraParams p;
  p.device = config.camera.device;
  p.fourcc = cc.fourcc;
  p.width = cc.width;
  p.height = cc.height;
  p.fps = cc.fps;
  p.capture = captureParams(cc);
  return p;
}

drivers::VideoReplayParams videoReplayParams(const RobotConfig& config) {
  const CameraCaptureConfig& cc = config.camera_capture;
  drivers::VideoReplayParams p;
  p.path = cc.video;
  p.rate_fps = cc.rate;
  p.loop = cc.loop;
  p.capture = captureParams(cc);
  return p;
}

Expected<std::unique_ptr<drivers::Camera>> makeCamera(const RobotConfig& config, const rtos::Clock& clock,
                                                      std::vector<std::string>* warnings) {
  const std::string& backend = config.camera.backend;
  const std::string who = config.source.string() + ": [camera] backend \"" + backend + "\": ";
  auto captured = [&](Expected<std::unique_ptr<drivers::CaptureCamera>> cam)
      -> Expected<std::unique_ptr<drivers::Camera>> {
    if (!cam) return makeError(who + cam.error().message);
    if (warnings != nullptr)
      for (const auto& w : (*cam)->warnings()) warnings->push_back(w);
    return std::unique_ptr<drivers::Camera>(std::move(*cam));
  };
  if (backend == "v4l2") return captured(drivers::openV4l2Camera(v4l2CameraParams(config), clock));
  if (backend == "video") return captured(drivers::openVideoReplayCamera(videoReplayParams(config), clock));
  if (backend == "replay") {
    auto cam = drivers::ImageReplayCamera::openFolder(config.camera.device, clock, false);
    if (!cam) return makeError(who + cam.error().message);
    return std::unique_ptr<drivers::Camera>(std::make_unique<drivers::ImageReplayCamera>(std::move(*cam)));
  }
  return makeError(who + "this camera is the simulated world's (SimHardware), not made here");
}

}  // namespace vigil::app
