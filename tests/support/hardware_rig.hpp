#pragma once
// The robot's own devices stood in for on this machine, for the tests of
// app::HardwareDevices and `vigil doctor`: an ARCOS controller simulator on
// a real pty stepped by its own thread (as the controller board runs beside
// the computer), and a short video clip for the "video" camera backend.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>
#include <thread>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "vigil/drivers/hw/arcos_simulator.hpp"

namespace vigil::test {

// A short MJPG clip, by default of equirect-360's size (1024 x 512), each
// frame different, for a replay in a loop.
inline std::filesystem::path writeClip(const std::filesystem::path& dir, cv::Size size = {1024, 512}) {
  const std::filesystem::path path = dir / "clip.avi";
  cv::VideoWriter w(path.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 15.0, size);
  EXPECT_TRUE(w.isOpened()) << "OpenCV cannot write MJPG .avi here";
  for (int i = 0; i < 15; ++i) {
    cv::Mat m(size, CV_8UC3, cv::Scalar(40 + 8 * i, 90, 160));
    cv::circle(m, {size.width / 10 + 40 * i, size.height / 2}, size.height / 8, cv::Scalar(250, 250, 250),
               -1);
    w.write(m);
  }
  w.release();
  return path;
}

// The ARCOS controller on a pty, stepped by its own thread on the steady
// clock while run() is on.
class ArcosController {
 public:
  explicit ArcosController(const std::filesystem::path& dir) : sim_(params(dir)) {
    if (auto r = sim_.start(); !r) ADD_FAILURE() << r.error().message;
  }
  ~ArcosController() { pause(); }
  ArcosController(const ArcosController&) = delete;
  ArcosController& operator=(const ArcosController&) = delete;
  void run() {
    done_ = false;
    thread_ = std::thread([this] {
      while (!done_.load()) {
        sim_.step(nowNs());
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
    });
  }
  // Stops the thread; the simulator's state may be read until run() again.
  void pause() {
    done_ = true;
    if (thread_.joinable()) thread_.join();
  }
  const drivers::hw::ArcosSimulator& sim() const { return sim_; }
  std::string path() const { return sim_.devicePath(); }

 private:
  static std::int64_t nowNs() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }
  static drivers::hw::ArcosSimulatorParams params(const std::filesystem::path& dir) {
    drivers::hw::ArcosSimulatorParams p;
    p.link_path = (dir / ("pioneer-" + std::to_string(::getpid()))).string();
    return p;
  }
  drivers::hw::ArcosSimulator sim_;
  std::atomic<bool> done_{true};
  std::thread thread_;
};

}  // namespace vigil::test
