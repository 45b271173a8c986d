#pragma once
// The firmware's tasks (docs/architecture.md "Tasks"): the same bodies run on
// the robot's real-time threads and, in simulation, in the lockstep
// scheduler. Each body is called at its release time with that time; nothing
// here reads a clock or sleeps.
//
//   control  camera rate  TEACH: joystick -> base, reference selection
//                         PATROL: navigation step -> base
//   safety   50 Hz        camera / base-link silence, e-stop, released deadman,
//                         control deadline misses, lost localisation
//                         -> SAFE_STOP (zero velocity at once)
//   anomaly  latest frame  PATROL / ALARM: colour unwarp, detector against the
//                         bracketing references, particle filter, track gate,
//                         alarm logic -> ALARM; drops frames rather than queueing
//   io       20 Hz        buttons, lamps and siren, route writing, route
//                         loading, alarm snapshots and the event log
//
// The table itself (priorities, rates, budgets) is app/task_table.hpp.
//
// Inter-task data are plain fixed-size structs. The control body allocates
// nothing: frames, panoramas and the teach hand-over slots are allocated
// when the firmware is created or when a mission starts.
#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/app/alarm.hpp"
#include "vigil/app/camera_config.hpp"
#include "vigil/app/event_log.hpp"
#include "vigil/app/mission.hpp"
#include "vigil/app/route_store.hpp"
#include "vigil/app/task_table.hpp"
#include "vigil/drivers/base.hpp"
#include "vigil/drivers/camera.hpp"
#include "vigil/drivers/gpio.hpp"
#include "vigil/drivers/joystick.hpp"
#include "vigil/dsp/anomaly_factory.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/dsp/navigator.hpp"
#include "vigil/dsp/particle_tracker.hpp"
#include "vigil/dsp/remap.hpp"
#include "vigil/dsp/route_model.hpp"
#include "vigil/dsp/unwarp.hpp"
#include "vigil/rtos/pi_mutex.hpp"

namespace vigil::app {

struct SafetyParams {
  std::int64_t camera_timeout_ns = 200'000'000;  // no frame for 200 ms -> safe stop
  std::int64_t base_timeout_ns = 300'000'000;    // no odometry for 300 ms -> safe stop
  // The control task ending after its next release this many times in a
  // row -> safe stop (commands are then older than the loop assumes).
  int control_miss_limit = 3;
  // Lost localisation (paper §3.4's posterior mass near its peak,
  // NavigationState::confidence_mass): below the floor the robot slows to
  // slow_factor of its speed; below it for confidence_timeout_ns -> safe
  // stop. The patrol resumes only once the mass is back above the floor
  // and the patrol button is pressed. In the simulated patrols the mass
  // stays within 0.83-0.98 (seed 3, all three worlds); with the lens covered
  // it falls below 0.5 about 4.5 s later (test_firmware_safety).
  double confidence_floor = 0.5;
  double confidence_slow_factor = 0.5;
  std::int64_t confidence_timeout_ns = 1'000'000'000;
  // TEACH: the deadman let go (or the pad lost) while the operator was
  // driving -> safe stop. Letting go with the stick centred is a pause.
  bool deadman_fault = true;
};

// The anomaly task (paper §4-5; docs/algorithms.md §6-7).
struct AnomalyTaskParams {
  bool enabled = true;
  std::string method = "robust";  // dsp::anomalyMethods(); robust: no false alarms in the closed-loop tests
  dsp::AnomalyDetectorParams detector;
  // The anomaly panorama: finer than the navigation one (docs/algorithms.md
  // "Coordinates": 720 x 128), same elevation range as the camera's panorama.
  // The route stores its colour references at this size.
  int panorama_width = 720;
  int panorama_height = 128;
  dsp::ParticleTrackerParams tracker;
  // Objects followed at once, each by its own §5 filter and gate: the first
  // filter sees the whole mask, each next one the mask less the columns of
  // the blobs that those before it hold (a walker in view takes the single
  // filter for the whole pass, and a suitcase beside the route was never
  // followed long enough to alarm: docs/anomaly.md "Two targets").
  int targets = 2;
  dsp::TrackGateParams gate;
  AlarmParams alarm;
};

struct FirmwareParams {
  TaskRates tasks;
  CameraConfig camera;
  dsp::NavigatorParams navigator;
  dsp::ReferenceSelectorParams selector;
  drivers::TeleopMapping teleop;
  std::filesystem::path route_file;
  MissionOptions mission;
  SafetyParams safety;
  AnomalyTaskParams anomaly;
  // The event log (events.jsonl) and the alarm snapshots go here; empty =
  // none written.
  std::filesystem::path events_dir;
};

struct FirmwareDevices {
  drivers::Camera* camera = nullptr;        // required
  drivers::BaseDriver* base = nullptr;      // required
  drivers::Joystick* joystick = nullptr;    // required for teaching
  drivers::GpioOutputs* outputs = nullptr;  // lamps and siren; optional
  drivers::GpioButtons* buttons = nullptr;  // teach / patrol / reset; optional (press() also works)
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

// What the anomaly task published last.
struct AnomalyStatus {
  std::int64_t stamp_ns = 0;  // capture time of the frame it processed last
  std::uint64_t frame_sequence = 0;
  std::uint64_t frames_processed = 0;
  std::uint64_t frames_dropped = 0;  // offered by control while the task was busy
  double route_distance_m = 0.0;
  int reference = -1;             // the matched reference
  int anomaly_pixels = 0;         // in the whole mask
  dsp::TrackEstimate estimate{};  // the first filter's (the whole mask)
  bool track_confirmed = false;
  // Every filter's (AnomalyTaskParams::targets of them; the first as above).
  int targets = 0;
  std::array<dsp::TrackEstimate, kMaxTrackTargets> target_estimates{};
  std::array<bool, kMaxTrackTargets> target_confirmed{};
  // Each filter's object's height above the floor this frame (TrackObservation::height_m; NaN unknown).
  std::array<double, kMaxTrackTargets> target_height_m{};
  std::uint32_t alarms = 0;
};
static_assert(std::is_trivially_copyable_v<AnomalyStatus>);

class Firmware {
 public:
  static Expected<std::unique_ptr<Firmware>> create(const FirmwareParams& params,
                                                    const FirmwareDevices& devices);

  // Task bodies, called at their release times.
  void control(std::int64_t now_ns);
  void safety(std::int64_t now_ns);
  void io(std::int64_t now_ns);
  void anomaly(std::int64_t now_ns);

  // A button press (teach / patrol / reset), as the io task receives it
  // (the io task's thread: it loads routes and opens files).
  void press(MissionInput button, std::int64_t now_ns);

  // On the robot the anomaly task sleeps until the control task hands it a
  // frame: this is called (from the control task) after each hand-over.
  // Set before the tasks start; must not block.
  void setAnomalyTrigger(std::function<void()> trigger) { anomaly_trigger_ = std::move(trigger); }

  // The runtime reports when each control body ended (the real-time task's
  // clock, or the lockstep clock a slow body pushed on). A body that ends
  // after its next release is a deadline miss; the safety task stops the
  // robot after SafetyParams::control_miss_limit in a row.
  void controlFinished(std::int64_t release_ns, std::int64_t finished_ns);
  int controlMissesInRow() const { return control_misses_in_row_.load(std::memory_order_relaxed); }

  // Safe to read from any thread (a copy the transitions keep up to date).
  MissionState state() const { return state_.load(std::memory_order_acquire); }
  const ControlStatus& status() const { return status_; }
  // Every transition so far, oldest first (the event log drains it; the
  // first kTransitionHistory are kept).
  const std::vector<MissionTransition>& transitions() const { return transitions_; }
  const std::filesystem::path& eventLogPath() const { return event_log_.path(); }
  // A line in the event log ("shutdown", ...): the io task's thread, or any
  // thread once the tasks have stopped.
  void logNote(std::int64_t now_ns, std::string_view kind, std::string_view detail) {
    event_log_.note(now_ns, kind, detail);
  }
  std::string_view patrolRefusal() const { return mission_.refused(); }
  // The frame the control task used last (raw camera image), for recording.
  const cv::Mat& lastFrame() const { return frame_.image; }
  const dsp::Unwarper& unwarper() const { return unwarper_; }
  const dsp::RouteGeometry* route() const { return route_ ? &*route_ : nullptr; }

  const AnomalyStatus& anomalyStatus() const { return anomaly_status_; }
  // Every alarm so far, in order (appended by the io task once written).
  const std::vector<AlarmEvent>& alarms() const { return alarms_; }
  // The anomaly task's last live colour panorama, aligned matched reference
  // and mask (anomaly panorama size; empty before the first frame).
  const cv::Mat& anomalyLive() const { return anomaly_live_; }
  const cv::Mat& anomalyReference() const { return anomaly_ref_; }
  // The other bracketing reference, aligned (the matched one again at the
  // route's ends).
  const cv::Mat& anomalyOtherReference() const {
    return other_is_matched_ ? anomaly_ref_ : anomaly_ref_other_;
  }
  const cv::Mat& anomalyMask() const { return anomaly_mask_; }
  const dsp::PanoramaSpec& anomalyPanorama() const { return anomaly_spec_; }
  const dsp::ParticleTracker* tracker() const {
    return targets_.empty() ? nullptr : &targets_.front().tracker;
  }

 private:
  Firmware(const FirmwareParams& params, const FirmwareDevices& devices, dsp::Unwarper unwarper,
           std::optional<dsp::Unwarper> anomaly_unwarper, std::unique_ptr<dsp::AnomalyDetector> detector);

  // A reference on its way to the route file: the grey panorama the
  // navigation correlates and the colour one anomaly detection compares.
  struct TeachSlot {
    RouteReferenceMeta meta;
    std::array<cv::Mat, 2> images;  // grey, colour; allocated once
  };
  static constexpr std::size_t kTeachSlots = 16;

  enum class Fault : std::uint8_t { kNone, kCamera, kBase, kEstop, kDeadline, kDeadman, kLocalisation };
  static constexpr std::size_t kTransitionHistory = 1024;

  // Takes the input to the state machine under mission_mutex_ (any task).
  std::optional<MissionTransition> transition(MissionInput input, std::int64_t now_ns,
                                              const MissionDetail& detail = {});
  void apply(const std::optional<MissionTransition>& t);  // mission_mutex_ held
  bool faultActive() const;
  void raiseFault(Fault fault, const MissionDetail& why, std::int64_t now_ns);
  void trackConfidence(const dsp::NavigationState& nav, std::int64_t now_ns);
  // Odometry since the last frame -> navigation step -> status, confidence.
  const dsp::NavigationState& stepNavigator(std::int64_t now_ns, const drivers::BaseOdometry& odometry,
                                            bool have_odometry);
  void writeTransitions();
  void logLoopCounters(std::int64_t now_ns);
  // from_control: also record the zero command in the control status.
  void stopBase(std::int64_t now_ns, bool from_control = true);
  void controlTeach(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry);
  void controlPatrol(std::int64_t now_ns, const drivers::BaseOdometry& odometry, bool have_odometry);
  Expected<void> startTeach();
  void finishTeach(std::int64_t now_ns);
  Expected<void> loadRoute();
  void drainTeachSlots(std::int64_t now_ns);
  void offerAnomalyFrame(const dsp::NavigationState& nav, const drivers::BaseOdometry& odometry,
                         bool have_odometry);
  void startPass();
  void driveOutputs(std::int64_t now_ns);
  void writeAlarms();

  FirmwareParams params_;
  FirmwareDevices devices_;
  dsp::Unwarper unwarper_;
  mutable rtos::PiMutex mission_mutex_;  // guards mission_, transitions_ and their counters
  MissionStateMachine mission_;
  std::atomic<MissionState> state_{MissionState::kIdle};
  std::atomic<MissionState> interrupted_{MissionState::kIdle};  // what the last fault interrupted
  std::vector<MissionTransition> transitions_;                  // capacity kTransitionHistory, never grown
  std::size_t transitions_logged_ = 0;
  std::size_t transitions_dropped_ = 0;
  EventLog event_log_;
  bool refusal_pending_ = false;  // the io task logs a refused button and blinks the lamp
  MissionDetail refusal_;
  std::int64_t refusal_blink_until_ns_ = 0;
  Fault fault_ = Fault::kNone;

  // Read by the safety task, written by control (atomics: on the robot they
  // are different threads).
  std::atomic<std::int64_t> last_frame_atomic_ns_{-1};  // capture time of the last frame, -1 none
  std::atomic<int> control_misses_in_row_{0};
  std::atomic<std::uint64_t> control_misses_total_{0};
  static constexpr std::int64_t kCounterLogPeriodNs = 5'000'000'000;
  std::int64_t next_counter_log_ns_ = 0;  // io task
  std::uint64_t logged_frames_dropped_ = 0;
  std::uint64_t logged_control_misses_ = 0;
  std::atomic<std::int64_t> deadman_dropped_ns_{-1};  // when the operator let go mid-drive
  std::atomic<std::int64_t> low_confidence_since_ns_{-1};
  std::atomic<bool> localised_{true};  // confidence above the floor at the last step
  bool teach_driving_ = false;         // the last TEACH command moved the robot
  bool teach_pad_seen_ = false;

  // Control task state.
  drivers::CameraFrame frame_;
  ControlStatus status_{};
  drivers::BaseOdometry last_odometry_{};
  bool have_last_odometry_ = false;

  // Teaching: the control task fills slots, the io task writes them.
  std::optional<dsp::BilinearRemap> teach_frontend_;  // the same unwarp + luma as patrol
  dsp::ReferenceSelector selector_;
  std::array<TeachSlot, kTeachSlots> teach_slots_{};
  std::atomic<std::size_t> teach_filled_{0};   // slots control filled (a running count)
  std::atomic<std::size_t> teach_written_{0};  // slots io wrote
  std::uint32_t teach_index_ = 0;
  std::atomic<std::size_t> teach_dropped_{0};
  std::optional<RouteWriter> writer_;
  bool finish_teach_requested_ = false;
  std::atomic<bool> abandon_teach_{false};  // set by the safety task, acted on by io (file work)

  // Patrol: the route and its reference spectra (loaded at PATROL entry).
  std::optional<dsp::RouteGeometry> route_;
  dsp::InMemoryReferenceSpectra spectra_;
  std::unique_ptr<dsp::Navigator> navigator_;
  std::atomic<bool> route_valid_{false};
  MissionDetail route_problem_;

  // Anomaly task. Control hands over the raw frame and the navigation state
  // in one slot; a frame offered while the slot is full is dropped.
  struct AnomalyInput {
    cv::Mat raw;  // allocated once, camera size
    dsp::NavigationState nav{};
    std::int64_t stamp_ns = 0;
    std::uint64_t sequence = 0;
    // The robot's odometry pose when the frame was offered: places what the
    // anomaly task tracks in the world (alarm.hpp).
    bool has_pose = false;
    double x_m = 0.0;
    double y_m = 0.0;
    double heading_rad = 0.0;
    std::atomic<bool> full{false};  // control sets it, the anomaly task clears it
  };
  // An alarm waiting for the io task: the event and its snapshot images.
  struct AlarmSlot {
    AlarmEvent event;
    cv::Mat live, reference, mask;                // allocated once, anomaly panorama size
    std::vector<float> particles_x, particles_y;  // reserved once
  };
  static constexpr std::size_t kAlarmSlots = 4;
  dsp::PanoramaSpec anomaly_spec_;
  std::optional<dsp::Unwarper> anomaly_unwarper_;
  std::optional<dsp::BilinearRemap> anomaly_frontend_;  // colour, anomaly panorama
  std::unique_ptr<dsp::AnomalyDetector> detector_;
  // One followed object (AnomalyTaskParams::targets): §5's filter and the gate.
  struct TrackTarget {
    dsp::ParticleTracker tracker;
    dsp::TrackGate gate;
  };
  std::vector<TrackTarget> targets_;  // built at start-up
  std::optional<AlarmLogic> alarm_logic_;
  // Queues an alarm's snapshot for the io task; false when the slots are full.
  bool queueAlarm(const AlarmEvent& alarm, const dsp::ParticleTracker& tracker);
  std::vector<cv::Mat> colour_refs_;  // loaded at PATROL entry
  AnomalyInput anomaly_input_;
  AnomalyStatus anomaly_status_{};
  cv::Mat anomaly_live_, anomaly_ref_, anomaly_ref_other_, anomaly_mask_;
  // Where the bracketing pair disagree with each other (the robust method
  // seeds only where they agree): computed once per pair, in the matched
  // reference's own azimuth, and rolled with it every frame. Anomaly task
  // only; forgotten at the start of each pass (a new route may be loaded).
  int disagreement_matched_ = -1;
  int disagreement_other_ = -1;
  cv::Mat other_in_matched_azimuth_, pair_disagreement_, anomaly_disagreement_;
  cv::Mat target_mask_;  // the mask less the columns of the blobs the earlier targets hold
  std::array<AlarmSlot, kAlarmSlots> alarm_slots_{};
  std::atomic<std::size_t> alarm_filled_{0};  // a running count: anomaly fills, io writes
  std::atomic<std::size_t> alarm_written_{0};
  std::atomic<bool> new_pass_{false};  // set by whoever starts a pass, acted on by the anomaly task
  std::atomic<std::uint64_t> anomaly_frames_dropped_{0};
  std::function<void()> anomaly_trigger_;
  std::size_t alarms_dropped_ = 0;
  std::vector<AlarmEvent> alarms_;
  bool other_is_matched_ = true;
};

}  // namespace vigil::app
