#pragma once
// The firmware's tasks (docs/architecture.md "Tasks"): the same bodies run on
// the robot's real-time threads and, in simulation, in the lockstep
// scheduler. Each body is called at its release time with that time; nothing
// here reads a clock or sleeps.
//
//   control  camera rate  TEACH: joystick -> base, reference selection
//                         PATROL: navigation step -> base
//   safety   50 Hz        camera / base-link silence -> SAFE_STOP (zero velocity at once)
//   io       event rate   buttons, route writing, route loading
//
// Inter-task data are plain fixed-size structs. The control body allocates
// nothing: frames, panoramas and the teach hand-over slots are allocated
// when the firmware is created or when a mission starts.
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/app/camera_config.hpp"
#include "vigil/app/mission.hpp"
#include "vigil/app/route_store.hpp"
#include "vigil/drivers/base.hpp"
#include "vigil/drivers/camera.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/navigator.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/unwarp.hpp"

namespace vigil::app {

struct SafetyParams {
  std::int64_t camera_timeout_ns = 200'000'000;  // no frame for 200 ms -> safe stop
  std::int64_t base_timeout_ns = 300'000'000;    // no odometry for 300 ms -> safe stop
};

struct FirmwareParams {
  CameraConfig camera;
  dsp::NavigatorParams navigator;
  dsp::ReferenceSelectorParams selector;
  drivers::TeleopMapping teleop;
  std::filesystem::path route_file;
  MissionOptions mission;
  SafetyParams safety;
};

struct FirmwareDevices {
  drivers::Camera* camera = nullptr;      // required
  drivers::BaseDriver* base = nullptr;    // required
  drivers::Joystick* joystick = nullptr;  // required for teaching
};

// What the control task published last (latest value, for telemetry).
struct ControlStatus {
  std::int64_t stamp_ns = 0;
  MissionState state = MissionState::kIdle;
  std::uint64_t frame_sequence = 0;
  dsp::NavigationState navigation{};  // valid in PATROL / ALARM
  double command_linear_mps = 0.0;
  double command_angular_radps = 0.0;
  int references_taught = 0;  // in TEACH
};
static_assert(std::is_trivially_copyable_v<ControlStatus>);

class Firmware {
 public:
  static Expected<std::unique_ptr<Firmware>> create(const FirmwareParams& params,
                                                    const FirmwareDevices& devices);

  // Task bodies, called at their release times.
  void control(std::int64_t now_ns);
  void safety(std::int64_t now_ns);
  void io(std::int64_t now_ns);

  // A button press (teach / patrol / reset), as the io task receives it.
  void press(MissionInput button, std::int64_t now_ns);

  MissionState state() const { return mission_.state(); }
  const ControlStatus& status() const { return status_; }
  // Every transition so far, oldest first (the event log drains it).
  const std::vector<MissionTransition>& transitions() const { return transitions_; }
  std::string_view patrolRefusal() const { return mission_.refused(); }
  // The frame the control task used last (raw camera image), for recording.
  const cv::Mat& lastFrame() const { return frame_.image; }
  const dsp::Unwarper& unwarper() const { return unwarper_; }
  const dsp::RouteGeometry* route() const { return route_ ? &*route_ : nullptr; }

 private:
  Firmware(const FirmwareParams& params, const FirmwareDevices& devices, dsp::Unwarper unwarper);

  // A reference on its way to the route file: the grey panorama the
  // navigation correlates and the colour one anomaly detection compares.
  struct TeachSlot {
    RouteReferenceMeta meta;
    std::array<cv::Mat, 2> images;  // grey, colour; allocated once
  };
  static constexpr std::size_t kTeachSlots = 16;

  void apply(const std::optional<MissionTransition>& t);
  void stopBase(std::int64_t now_ns);
  void controlTeach(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry);
  void controlPatrol(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry);
  void startTeach(std::int64_t now_ns);
  void finishTeach(std::int64_t now_ns);
  Expected<void> loadRoute();
  void drainTeachSlots(std::int64_t now_ns);

  FirmwareParams params_;
  FirmwareDevices devices_;
  dsp::Unwarper unwarper_;
  MissionStateMachine mission_;
  std::vector<MissionTransition> transitions_;

  // Control task state.
  drivers::CameraFrame frame_;
  std::int64_t last_frame_ns_ = 0;
  bool have_frame_ = false;
  ControlStatus status_{};
  drivers::BaseOdometry last_odometry_{};
  bool have_last_odometry_ = false;

  // Teaching: the control task fills slots, the io task writes them.
  std::optional<dsp::BilinearRemap> teach_frontend_;  // the same unwarp + luma as patrol
  dsp::ReferenceSelector selector_;
  std::array<TeachSlot, kTeachSlots> teach_slots_{};
  std::size_t teach_head_ = 0;   // next slot the io task writes
  std::size_t teach_count_ = 0;  // filled, not yet written
  std::uint32_t teach_index_ = 0;
  std::size_t teach_dropped_ = 0;
  std::optional<RouteWriter> writer_;
  bool finish_teach_requested_ = false;
  bool abandon_teach_ = false;  // set by the safety task, acted on by io (file work)

  // Patrol: the route and its reference spectra (loaded at PATROL entry).
  std::optional<dsp::RouteGeometry> route_;
  dsp::InMemoryReferenceSpectra spectra_;
  std::unique_ptr<dsp::Navigator> navigator_;
  bool route_valid_ = false;
  MissionDetail route_problem_;
};

}  // namespace vigil::app
