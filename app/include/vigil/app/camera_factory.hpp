#pragma once
// The firmware's camera made from the robot file's [camera] table, for the
// backends that are not the simulated world's own renderer: "replay" (an
// image folder, ImageReplayCamera), "v4l2" (V4l2Source on the capture
// thread) and "video" (VideoReplaySource on the capture thread). The sim
// camera belongs to SimHardware, which renders the world.
#include <memory>
#include <string>
#include <vector>

#include "vigil/app/robot_config.hpp"
#include "vigil/drivers/camera.hpp"
#include "vigil/drivers/v4l2_camera.hpp"
#include "vigil/drivers/video_replay_camera.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::app {

// The drivers' parameters from a parsed configuration (pure; for tests too).
drivers::V4l2CameraParams v4l2CameraParams(const RobotConfig& config);
drivers::VideoReplayParams videoReplayParams(const RobotConfig& config);

// Opens the configured camera (a capture backend's thread starts here).
// Errors name the source file, the backend and the device. Lines for the
// log (a format mismatch) are appended to `warnings` when given. `clock`
// must outlive the camera. backend = "sim" is an error: SimHardware owns it.
Expected<std::unique_ptr<drivers::Camera>> makeCamera(const RobotConfig& config, const rtos::Clock& clock,
                                                      std::vector<std::string>* warnings = nullptr);

}  // namespace vigil::app
