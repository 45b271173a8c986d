#pragma once
// A V4L2 camera (a UVC webcam, a CSI camera behind a V4L2 driver) through
// OpenCV videoio's V4L2 backend (cv::CAP_V4L2), read on its own capture
// thread by CaptureCamera (capture_camera.hpp).
//
// Mode: the pixel format (MJPG: the camera compresses, OpenCV decodes with
// libjpeg on the capture thread; YUYV: uncompressed, converted to BGR), the
// size and the rate are asked for at open and read back. A size other than
// asked is an error (the camera model and the unwarper are for one size); a
// pixel format or rate other than asked is a warning (counted as
// kFormatMismatch): the image is still BGR at the right size, only the rate
// or the CPU cost differs. CAP_PROP_BUFFERSIZE 1 asks the driver for one
// buffer where it honours it, so that the frame read is the newest and not
// one waiting in a queue of four.
//
// Timestamps: the injected clock's now() when read() returns. OpenCV's
// CAP_PROP_POS_MSEC on V4L2 is the v4l2_buffer timestamp (taken by the
// kernel at the start or end of the frame), but its clock is the driver's
// (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC for uvcvideo, not guaranteed elsewhere,
// and OpenCV does not expose the flag), while the firmware compares every
// stamp with the injected clock (the safety task's camera timeout), which in
// a test or a lockstep run is not CLOCK_MONOTONIC at all. The injected clock
// is always on the right time line; the price is a constant latency (the
// transfer and decode, about one frame period) that the stamp does not
// subtract. See docs/drivers-camera.md.
#include <memory>
#include <string>

#include "vigil/drivers/capture_camera.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers {

struct V4l2CameraParams {
  std::string device;           // /dev/videoN or a stable /dev/v4l/by-id/... link
  std::string fourcc = "MJPG";  // "MJPG" or "YUYV"
  int width = 640;
  int height = 480;
  double fps = 30.0;
  CaptureParams capture;  // stall timeout, reconnect period, thread
};

// Checks the parameters without touching the device; errors name the key
// ("v4l2 camera: fourcc must be \"MJPG\" or \"YUYV\" (got \"H264\")").
Expected<void> validate(const V4l2CameraParams& params);

// The source on its own (tests, and CaptureCamera's reopen after a read error).
class V4l2Source final : public FrameSource {
 public:
  V4l2Source(V4l2CameraParams params, const rtos::Clock& clock);
  ~V4l2Source() override;
  Expected<void> open(std::vector<std::string>& mismatches) override;
  void close() override;
  SourceRead read(cv::Mat& into, rtos::TimeNs& stamp_ns, const std::atomic<bool>& stop) override;
  std::string describe() const override;
  cv::Size frameSize() const override { return {params_.width, params_.height}; }

 private:
  struct Impl;
  V4l2CameraParams params_;
  const rtos::Clock* clock_;
  std::unique_ptr<Impl> impl_;  // the cv::VideoCapture (videoio stays out of this header)
};

// Validates, opens the device (errors name the device and the step: "v4l2
// camera /dev/video7: open: no such device file") and starts the capture thread.
Expected<std::unique_ptr<CaptureCamera>> openV4l2Camera(const V4l2CameraParams& params,
                                                        const rtos::Clock& clock);

}  // namespace vigil::drivers
