// The camera's capture thread (CaptureCamera), the video/image replay and
// the V4L2 backend's validation and open errors. The replay runs on a
// ManualClock the test advances: one frame per due time passed, stamped with
// its due time. The fault tests drive a scripted source that delivers,
// stalls, fails and refuses to reopen on command.
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "allocation_counter.hpp"
#include "test_data.hpp"
#include "vigil/app/camera_factory.hpp"
#include "vigil/app/robot_config.hpp"
#include "vigil/drivers/capture_camera.hpp"
#include "vigil/drivers/v4l2_camera.hpp"
#include "vigil/drivers/video_replay_camera.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers {
namespace {

namespace fs = std::filesystem;
using rtos::kNsPerMs;
using rtos::TimeNs;
using SteadyClock = std::chrono::steady_clock;

constexpr TimeNs kStart = 1'000 * kNsPerMs;  // the ManualClock's start: not 0, so a zero stamp is wrong

// Frame i of the test videos: a flat colour that survives MJPEG (blue = 20 i).
cv::Mat testImage(int i, cv::Size size = {64, 48}) {
  return {size, CV_8UC3, cv::Scalar(20 * i, 100, 200)};
}
int blueOf(const cv::Mat& m) {
  return m.at<cv::Vec3b>(m.rows / 2, m.cols / 2)[0];
}

fs::path writeVideo(const fs::path& dir, int frames, double fps) {
  const fs::path path = dir / "clip.avi";
  cv::VideoWriter w(path.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), fps, cv::Size(64, 48));
  EXPECT_TRUE(w.isOpened()) << "OpenCV cannot write MJPG .avi here";
  for (int i = 0; i < frames; ++i) w.write(testImage(i));
  w.release();
  return path;
}

// Polls grab() until it returns something other than kNoFrame or `timeout`
// of real time passed; keeps the longest single grab() call in `longest`.
GrabStatus grabWithin(Camera& cam, CameraFrame& frame, SteadyClock::duration& longest,
                      std::chrono::milliseconds timeout = std::chrono::milliseconds(3000)) {
  const auto end = SteadyClock::now() + timeout;
  for (;;) {
    const auto t0 = SteadyClock::now();
    const GrabStatus s = cam.grab(frame);
    longest = std::max(longest, SteadyClock::now() - t0);
    if (s != GrabStatus::kNoFrame || SteadyClock::now() > end) return s;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
}

double ms(SteadyClock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

// --------------------------------------------------------------------------
// Video replay

TEST(VideoReplay, DeliversEveryFrameOnTheRecordedTimelineThenEndOfStream) {
  const fs::path dir = test::scratchDir("video_replay_timeline");
  const fs::path video = writeVideo(dir, 10, 25.0);
  rtos::ManualClock clock(kStart);
  VideoReplayParams p;
  p.path = video;
  p.capture.stall_timeout_ns = 5'000 * kNsPerMs;  // the test's pauses are no stall
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_NE((*cam)->describe().find("clip.avi"), std::string::npos) << (*cam)->describe();

  CameraFrame frame;
  SteadyClock::duration longest{};
  for (int k = 0; k < 10; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk) << "frame " << k;
    EXPECT_EQ(frame.sequence, static_cast<std::uint64_t>(k));
    EXPECT_EQ(frame.capture_time_ns, kStart + k * 40 * kNsPerMs) << "frame " << k;
    EXPECT_EQ(frame.image.size(), cv::Size(64, 48));
    EXPECT_NEAR(blueOf(frame.image), 20 * k, 8) << "frame " << k << " out of order";
    // The next frame is not due yet: nothing until the clock gets there.
    // After the last one the end is known at once (the read ahead failed).
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (k < 9) {
      EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame) << "frame " << k + 1 << " came early";
      clock.advance(40 * kNsPerMs);
    }
  }
  EXPECT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kEndOfStream);
  clock.advance(40 * kNsPerMs);
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kEndOfStream);
  const CameraHealth h = (*cam)->health();
  EXPECT_TRUE(h.end_of_stream);
  EXPECT_EQ(h.level, HealthLevel::kOk);
  EXPECT_EQ(h.frames_captured, 10U);
  EXPECT_EQ(h.frames_delivered, 10U);
  EXPECT_EQ(h.frames_dropped, 0U);
  EXPECT_EQ(h.count(CameraFailure::kReadError), 0U);
  EXPECT_LT(ms(longest), 20.0) << "grab() blocked";
  std::printf("video replay: longest grab() %.3f ms\n", ms(longest));
}

TEST(VideoReplay, LoopKeepsTheTimelineGoing) {
  const fs::path dir = test::scratchDir("video_replay_loop");
  const fs::path video = writeVideo(dir, 5, 25.0);
  rtos::ManualClock clock(kStart);
  VideoReplayParams p;
  p.path = video;
  p.loop = true;
  p.capture.stall_timeout_ns = 5'000 * kNsPerMs;
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};
  for (int k = 0; k < 13; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk) << "frame " << k;
    EXPECT_EQ(frame.sequence, static_cast<std::uint64_t>(k));
    // Pass 2 starts one frame period after the last frame of pass 1.
    EXPECT_EQ(frame.capture_time_ns, kStart + k * 40 * kNsPerMs) << "frame " << k;
    EXPECT_NEAR(blueOf(frame.image), 20 * (k % 5), 8) << "frame " << k;
    clock.advance(40 * kNsPerMs);
  }
  EXPECT_FALSE((*cam)->health().end_of_stream);
}

// On the robot's clock the replay is paced in real time: never faster than
// recorded, and each frame is there soon after its due time.
TEST(VideoReplay, PacedOnAMonotonicClock) {
  const fs::path dir = test::scratchDir("video_replay_monotonic");
  const fs::path video = writeVideo(dir, 10, 25.0);
  rtos::MonotonicClock clock;
  VideoReplayParams p;
  p.path = video;
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};
  TimeNs first = -1;
  TimeNs latest_arrival = 0;
  for (int k = 0; k < 10; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk) << "frame " << k;
    const TimeNs arrived = clock.now();
    if (first < 0) first = frame.capture_time_ns;
    EXPECT_EQ(frame.capture_time_ns, first + k * 40 * kNsPerMs);
    EXPECT_GE(arrived, frame.capture_time_ns) << "frame " << k << " delivered before it was due";
    latest_arrival = std::max(latest_arrival, arrived - frame.capture_time_ns);
  }
  // A generous bound (a loaded CI machine): this is about pacing, not latency.
  EXPECT_LT(latest_arrival, 200 * kNsPerMs);
  std::printf(
      "replay on MonotonicClock: latest frame %.3f ms after its due time (grab polled every 0.5 ms), "
      "longest grab() %.3f ms\n",
      static_cast<double>(latest_arrival) / 1e6, ms(longest));
}

TEST(VideoReplay, ConfiguredRateOverridesTheRecordedOne) {
  const fs::path dir = test::scratchDir("video_replay_rate");
  const fs::path video = writeVideo(dir, 4, 25.0);
  rtos::ManualClock clock(kStart);
  VideoReplayParams p;
  p.path = video;
  p.rate_fps = 10.0;
  p.capture.stall_timeout_ns = 5'000 * kNsPerMs;
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};
  for (int k = 0; k < 4; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
    EXPECT_EQ(frame.capture_time_ns, kStart + k * 100 * kNsPerMs);
    clock.advance(60 * kNsPerMs);  // 60 ms: not yet due
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (k == 3) break;  // the last one: the end is known at once
    EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame) << "frame " << k + 1 << " came early";
    clock.advance(40 * kNsPerMs);
  }
  EXPECT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kEndOfStream);
}

TEST(VideoReplay, ImageFolderAtItsConfiguredRate) {
  const fs::path dir = test::scratchDir("video_replay_folder");
  for (int i = 0; i < 3; ++i)
    cv::imwrite((dir / ("img" + std::to_string(i) + ".png")).string(), testImage(i));
  rtos::ManualClock clock(kStart);
  VideoReplayParams p;
  p.path = dir;
  p.rate_fps = 5.0;
  p.capture.stall_timeout_ns = 5'000 * kNsPerMs;
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
    EXPECT_EQ(frame.capture_time_ns, kStart + k * 200 * kNsPerMs);
    EXPECT_EQ(blueOf(frame.image), 20 * k);  // PNG: lossless
    clock.advance(200 * kNsPerMs);
  }
  EXPECT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kEndOfStream);
}

TEST(VideoReplay, ClearErrors) {
  rtos::ManualClock clock(kStart);
  const fs::path dir = test::scratchDir("video_replay_errors");
  VideoReplayParams p;
  p.path = dir / "missing.avi";
  auto cam = openVideoReplayCamera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("missing.avi: video: no such file"), std::string::npos)
      << cam.error().message;

  p.path = dir;  // a folder without a rate
  cam = openVideoReplayCamera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("rate"), std::string::npos) << cam.error().message;

  p.rate_fps = 5.0;  // a folder without images
  cam = openVideoReplayCamera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("no .png"), std::string::npos) << cam.error().message;

  {
    std::FILE* f = std::fopen((dir / "junk.avi").c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs("not a video", f);
    std::fclose(f);
  }
  p.path = dir / "junk.avi";
  p.rate_fps = 0.0;
  cam = openVideoReplayCamera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("junk.avi: open"), std::string::npos) << cam.error().message;
}

// --------------------------------------------------------------------------
// The capture machinery against a scripted source

// What the test tells the source, and what it saw. Shared: the camera owns
// the source, the test keeps this.
struct Script {
  std::mutex m;
  std::condition_variable cv;
  int frames_to_give = 0;  // read() delivers one per count, blocks while 0 (a stall)
  bool fail_next_read = false;
  int open_failures = 0;  // the next opens that fail (device still away)
  bool interrupted = false;
  int opens = 0;
  int closes = 0;
  int value = 0;  // blue of the next frame

  void give(int n = 1) {
    {
      const std::lock_guard<std::mutex> lock(m);
      frames_to_give += n;
    }
    cv.notify_all();
  }
  void failRead(int reopen_failures) {
    {
      const std::lock_guard<std::mutex> lock(m);
      fail_next_read = true;
      open_failures = reopen_failures;
    }
    cv.notify_all();
  }
  int openCount() {
    const std::lock_guard<std::mutex> lock(m);
    return opens;
  }
};

class ScriptedSource final : public FrameSource {
 public:
  ScriptedSource(std::shared_ptr<Script> script, const rtos::Clock& clock)
      : script_(std::move(script)), clock_(&clock) {}
  Expected<void> open(std::vector<std::string>& /*mismatches*/) override {
    const std::lock_guard<std::mutex> lock(script_->m);
    ++script_->opens;
    if (script_->open_failures > 0) {
      --script_->open_failures;
      return makeError("scripted camera: open: device away");
    }
    return {};
  }
  void close() override {
    const std::lock_guard<std::mutex> lock(script_->m);
    ++script_->closes;
  }
  SourceRead read(cv::Mat& into, TimeNs& stamp_ns, const std::atomic<bool>& /*stop*/) override {
    std::unique_lock<std::mutex> lock(script_->m);
    script_->cv.wait(
        lock, [&] { return script_->frames_to_give > 0 || script_->fail_next_read || script_->interrupted; });
    if (script_->interrupted) return SourceRead::kStopped;
    if (script_->fail_next_read) {
      script_->fail_next_read = false;
      return SourceRead::kError;
    }
    --script_->frames_to_give;
    into.create(48, 64, CV_8UC3);
    into.setTo(cv::Scalar(script_->value++, 0, 0));
    stamp_ns = clock_->now();
    return SourceRead::kFrame;
  }
  void interrupt() override {
    {
      const std::lock_guard<std::mutex> lock(script_->m);
      script_->interrupted = true;
    }
    script_->cv.notify_all();
  }
  std::string describe() const override { return "scripted camera"; }
  cv::Size frameSize() const override { return {64, 48}; }

 private:
  std::shared_ptr<Script> script_;
  const rtos::Clock* clock_;
};

Expected<std::unique_ptr<CaptureCamera>> openScripted(const std::shared_ptr<Script>& script,
                                                      const rtos::Clock& clock, CaptureParams p = {}) {
  return CaptureCamera::open(std::make_unique<ScriptedSource>(script, clock), p, clock);
}

// Waits (real time) until `pred` holds.
template <typename Pred>
bool eventually(Pred pred, std::chrono::milliseconds timeout = std::chrono::milliseconds(3000)) {
  const auto end = SteadyClock::now() + timeout;
  while (!pred()) {
    if (SteadyClock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

TEST(CaptureCamera, StallIsCountedWithinItsTimeoutAndGrabNeverBlocks) {
  auto script = std::make_shared<Script>();
  rtos::ManualClock clock(kStart);
  CaptureParams p;
  p.stall_timeout_ns = 100 * kNsPerMs;
  auto cam = openScripted(script, clock, p);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};

  script->give();
  ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
  EXPECT_EQ(frame.capture_time_ns, kStart);
  EXPECT_EQ((*cam)->health().level, HealthLevel::kOk);

  // The source now blocks in read(): grab() answers kNoFrame at once, every time.
  for (int i = 0; i < 200; ++i) {
    const auto t0 = SteadyClock::now();
    EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame);
    longest = std::max(longest, SteadyClock::now() - t0);
  }
  clock.advance(100 * kNsPerMs);  // exactly the timeout: not yet a stall
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame);
  EXPECT_EQ((*cam)->health().level, HealthLevel::kOk);
  EXPECT_EQ((*cam)->health().count(CameraFailure::kStall), 0U);
  clock.advance(1 * kNsPerMs);
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame);
  CameraHealth h = (*cam)->health();
  EXPECT_EQ(h.level, HealthLevel::kDegraded);
  EXPECT_EQ(h.count(CameraFailure::kStall), 1U);
  clock.advance(500 * kNsPerMs);  // a long stall is still one stall
  EXPECT_EQ((*cam)->health().count(CameraFailure::kStall), 1U);

  // Frames again: healthy, the count stays; a second stall counts again.
  script->give();
  ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
  EXPECT_EQ(frame.sequence, 1U);
  EXPECT_EQ(frame.capture_time_ns, kStart + 601 * kNsPerMs);
  h = (*cam)->health();
  EXPECT_EQ(h.level, HealthLevel::kOk);
  EXPECT_EQ(h.count(CameraFailure::kStall), 1U);
  clock.advance(150 * kNsPerMs);
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame);
  EXPECT_EQ((*cam)->health().count(CameraFailure::kStall), 2U);

  EXPECT_LT(ms(longest), 20.0) << "grab() blocked while the source was stalled";
  std::printf("stall: longest grab() %.3f ms over %d calls\n", ms(longest), 200);
  // close() interrupts the blocked read and returns.
  const auto c0 = SteadyClock::now();
  (*cam)->close();
  EXPECT_LT(ms(SteadyClock::now() - c0), 500.0);
}

TEST(CaptureCamera, ReadErrorReconnectsEveryPeriodAndFramesResume) {
  auto script = std::make_shared<Script>();
  rtos::ManualClock clock(kStart);
  CaptureParams p;
  p.stall_timeout_ns = 1'000 * kNsPerMs;
  p.reconnect_period_ns = 100 * kNsPerMs;
  auto cam = openScripted(script, clock, p);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  SteadyClock::duration longest{};
  script->give();
  ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
  EXPECT_EQ(script->openCount(), 1);

  script->failRead(2);  // unplugged: the read fails, the next two reopens too
  ASSERT_TRUE(eventually([&] { return (*cam)->health().count(CameraFailure::kReadError) == 1; }));
  EXPECT_EQ((*cam)->health().level, HealthLevel::kFailed);
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kFailed);
  // No reopen before the period has passed on the camera's clock.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(script->openCount(), 1);
  for (int attempt = 1; attempt <= 2; ++attempt) {
    clock.advance(100 * kNsPerMs);
    ASSERT_TRUE(eventually([&] { return script->openCount() == 1 + attempt; })) << "attempt " << attempt;
    ASSERT_TRUE(eventually([&] {
      return (*cam)->health().count(CameraFailure::kOpenFailed) == static_cast<std::uint32_t>(attempt);
    }));
    EXPECT_EQ((*cam)->health().level, HealthLevel::kFailed);
    EXPECT_EQ((*cam)->grab(frame), GrabStatus::kFailed);
  }
  clock.advance(100 * kNsPerMs);
  ASSERT_TRUE(eventually([&] { return (*cam)->health().count(CameraFailure::kReconnect) == 1; }));
  EXPECT_EQ(script->openCount(), 4);
  script->give(1);
  ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
  EXPECT_EQ(frame.sequence, 1U);
  EXPECT_EQ(frame.capture_time_ns, kStart + 300 * kNsPerMs);
  const CameraHealth h = (*cam)->health();
  EXPECT_EQ(h.level, HealthLevel::kOk);
  EXPECT_EQ(h.count(CameraFailure::kReadError), 1U);
  EXPECT_EQ(h.count(CameraFailure::kOpenFailed), 2U);
  EXPECT_EQ(h.count(CameraFailure::kReconnect), 1U);
  EXPECT_EQ(h.frames_captured, 2U);
  EXPECT_LT(ms(longest), 20.0);
}

TEST(CaptureCamera, LatestFrameWinsAndGrabDoesNotAllocate) {
  auto script = std::make_shared<Script>();
  rtos::ManualClock clock(kStart);
  auto cam = openScripted(script, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  CameraFrame frame;
  frame.image.create(48, 64, CV_8UC3);  // as the firmware preallocates it
  SteadyClock::duration longest{};
  script->give(5);  // five frames before anyone grabs
  ASSERT_TRUE(eventually([&] { return (*cam)->health().frames_captured == 5; }));
  ASSERT_EQ((*cam)->grab(frame), GrabStatus::kOk);
  EXPECT_EQ(blueOf(frame.image), 4) << "not the newest frame";
  EXPECT_EQ((*cam)->health().frames_dropped, 4U);
  EXPECT_EQ((*cam)->grab(frame), GrabStatus::kNoFrame);

  // Steady state: grab() itself allocates nothing.
  std::uint64_t allocations = 0;
  for (int i = 0; i < 20; ++i) {
    script->give();
    ASSERT_TRUE(
        eventually([&] { return (*cam)->health().frames_captured == static_cast<std::uint64_t>(6 + i); }));
    test::AllocationScope scope;
    const GrabStatus s = (*cam)->grab(frame);
    allocations += scope.count();
    ASSERT_EQ(s, GrabStatus::kOk);
  }
  EXPECT_EQ(allocations, 0U);
  EXPECT_LT(ms(longest), 20.0);
}

TEST(CaptureCamera, FirstOpenFailureIsAnError) {
  auto script = std::make_shared<Script>();
  script->open_failures = 1;
  rtos::ManualClock clock(kStart);
  auto cam = openScripted(script, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("device away"), std::string::npos);
  CaptureParams p;
  p.stall_timeout_ns = 0;
  cam = openScripted(script, clock, p);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("stall_timeout_ms"), std::string::npos) << cam.error().message;
}

// --------------------------------------------------------------------------
// V4L2

V4l2CameraParams goodV4l2() {
  V4l2CameraParams p;
  p.device = "/dev/video0";
  return p;
}

TEST(V4l2Camera, ValidationNamesTheKey) {
  EXPECT_TRUE(validate(goodV4l2()));
  struct Case {
    void (*bad)(V4l2CameraParams&);
    const char* key;
  };
  const Case cases[] = {
      {[](V4l2CameraParams& p) { p.device.clear(); }, "device"},
      {[](V4l2CameraParams& p) { p.fourcc = "H264"; }, "fourcc"},
      {[](V4l2CameraParams& p) { p.fourcc = "mjpg"; }, "fourcc"},
      {[](V4l2CameraParams& p) { p.width = 0; }, "width"},
      {[](V4l2CameraParams& p) { p.height = 100000; }, "height"},
      {[](V4l2CameraParams& p) { p.fps = 0.0; }, "fps"},
      {[](V4l2CameraParams& p) { p.fps = std::nan(""); }, "fps"},
      {[](V4l2CameraParams& p) { p.capture.stall_timeout_ns = 1; }, "stall_timeout_ms"},
      {[](V4l2CameraParams& p) { p.capture.reconnect_period_ns = 0; }, "reconnect_ms"},
  };
  for (const Case& c : cases) {
    V4l2CameraParams p = goodV4l2();
    c.bad(p);
    auto ok = validate(p);
    ASSERT_FALSE(ok) << c.key;
    EXPECT_NE(ok.error().message.find(c.key), std::string::npos) << ok.error().message;
  }
}

TEST(V4l2Camera, MissingDeviceIsAClearError) {
  rtos::ManualClock clock(kStart);
  V4l2CameraParams p = goodV4l2();
  p.device = "/dev/video97";
  auto cam = openV4l2Camera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("v4l2 camera /dev/video97: open: no such device file"),
            std::string::npos)
      << cam.error().message;
  // A file that exists but is no capture device.
  const fs::path dir = test::scratchDir("v4l2_not_a_device");
  {
    std::FILE* f = std::fopen((dir / "video0").c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fclose(f);
  }
  p.device = (dir / "video0").string();
  cam = openV4l2Camera(p, clock);
  ASSERT_FALSE(cam);
  EXPECT_NE(cam.error().message.find("cannot open it"), std::string::npos) << cam.error().message;
}

// Opt-in: a real camera. VIGIL_TEST_V4L2_DEVICE names it (default
// /dev/video0 when it exists); VIGIL_TEST_V4L2_FOURCC/WIDTH/HEIGHT the mode.
TEST(V4l2Camera, RealDeviceGrabsThirtyFrames) {
  const char* env = std::getenv("VIGIL_TEST_V4L2_DEVICE");
  const std::string device = env != nullptr ? env : "/dev/video0";
  std::error_code ec;
  if (!fs::exists(device, ec)) GTEST_SKIP() << "no V4L2 device " << device << " on this machine";
  V4l2CameraParams p;
  p.device = device;
  if (const char* f = std::getenv("VIGIL_TEST_V4L2_FOURCC")) p.fourcc = f;
  if (const char* w = std::getenv("VIGIL_TEST_V4L2_WIDTH")) p.width = std::atoi(w);
  if (const char* h = std::getenv("VIGIL_TEST_V4L2_HEIGHT")) p.height = std::atoi(h);
  rtos::MonotonicClock clock;
  auto cam = openV4l2Camera(p, clock);
  ASSERT_TRUE(cam) << cam.error().message;
  for (const auto& w : (*cam)->warnings()) std::printf("warning: %s\n", w.c_str());
  CameraFrame frame;
  SteadyClock::duration longest{};
  TimeNs first = -1;
  TimeNs last = -1;
  for (int k = 0; k < 30; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk) << "frame " << k;
    EXPECT_EQ(frame.image.size(), cv::Size(p.width, p.height));
    EXPECT_GT(frame.capture_time_ns, last);
    if (first < 0) first = frame.capture_time_ns;
    last = frame.capture_time_ns;
  }
  std::printf("v4l2 %s: 30 frames, %.1f fps measured, longest grab() %.3f ms\n", (*cam)->describe().c_str(),
              29e9 / static_cast<double>(last - first), ms(longest));
  EXPECT_LT(ms(longest), 20.0);
}

// --------------------------------------------------------------------------
// The camera made from the robot file

std::string robotFile(const std::string& camera_table) {
  return "[robot]\nroute_file = \"route.vgr\"\n[camera]\nfile = \"" VIGIL_SOURCE_DIR
         "/config/cameras/equirect-360.toml\"\n" +
         camera_table;
}

TEST(CameraFromConfig, VideoBackendReplaysTheConfiguredFile) {
  const fs::path dir = test::scratchDir("camera_from_config");
  writeVideo(dir, 3, 25.0);
  auto config = app::parseRobotConfig(robotFile("backend = \"video\"\nvideo = \"clip.avi\"\nrate = 10\n"),
                                      "robot.toml", dir);
  ASSERT_TRUE(config) << config.error().message;
  rtos::ManualClock clock(kStart);
  std::vector<std::string> warnings;
  auto cam = app::makeCamera(*config, clock, &warnings);
  ASSERT_TRUE(cam) << cam.error().message;
  EXPECT_TRUE(warnings.empty());
  CameraFrame frame;
  SteadyClock::duration longest{};
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kOk);
    EXPECT_EQ(frame.capture_time_ns, kStart + k * 100 * kNsPerMs);
    clock.advance(100 * kNsPerMs);
  }
  EXPECT_EQ(grabWithin(**cam, frame, longest), GrabStatus::kEndOfStream);
}

TEST(CameraFromConfig, V4l2ErrorNamesFileBackendAndDevice) {
  auto config =
      app::parseRobotConfig(robotFile("backend = \"v4l2\"\ndevice = \"/dev/video97\"\n"), "robot.toml", "/");
  ASSERT_TRUE(config) << config.error().message;
  EXPECT_EQ(app::v4l2CameraParams(*config).width, 1024);
  EXPECT_EQ(app::v4l2CameraParams(*config).capture.stall_timeout_ns, 200 * kNsPerMs);
  rtos::ManualClock clock(kStart);
  auto cam = app::makeCamera(*config, clock);
  ASSERT_FALSE(cam);
  EXPECT_EQ(cam.error().message,
            "robot.toml: [camera] backend \"v4l2\": v4l2 camera /dev/video97: open: no such device file "
            "(unplugged, or another /dev/videoN?)");
}

}  // namespace
}  // namespace vigil::drivers
