#pragma once
// A recorded camera: a video file (read by OpenCV videoio's FFmpeg backend,
// else its own MJPEG .avi reader) or a folder of images (name
// order), replayed at its recorded or a configured rate on the injected
// clock, optionally in a loop. Same interface and semantics as the V4L2
// camera, through the same capture thread (CaptureCamera): decoding happens
// on that thread ahead of the frame's due time, grab() takes what is there.
//
// Pacing and stamps: the first frame is due when it has been read (t0 on
// the injected clock); frame k is due at t0 + its presentation time (the
// file's pts, CAP_PROP_POS_MSEC) or at t0 + k / rate when a rate is given
// (an image folder needs one). The capture thread waits for the due time
// with waitUntil() (it never moves a ManualClock: a test advances the time
// and sees one frame per due time passed), and the frame is stamped with its
// due time, so the stamps are the recording's spacing exactly. In a loop the
// time line goes on: the first frame of the next pass is due one frame
// period after the last. Without loop, grab() returns kEndOfStream once the
// last frame has been taken.
//
// ImageReplayCamera (camera.hpp) stays for the synchronous case: all images
// decoded at open and one handed out per grab() whatever the clock.
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "vigil/drivers/capture_camera.hpp"
#include "vigil/dsp/expected.hpp"
#include "vigil/rtos/clock.hpp"

namespace vigil::drivers {

struct VideoReplayParams {
  std::filesystem::path path;  // a video file, or a folder of .png/.jpg/.jpeg/.bmp images
  double rate_fps = 0.0;       // 0: the file's own timing (a folder needs a rate > 0)
  bool loop = false;
  CaptureParams capture;
};

// Checks the parameters and that the path exists; errors name the key.
Expected<void> validate(const VideoReplayParams& params);

class VideoReplaySource final : public FrameSource {
 public:
  VideoReplaySource(VideoReplayParams params, const rtos::Clock& clock);
  ~VideoReplaySource() override;
  Expected<void> open(std::vector<std::string>& mismatches) override;
  void close() override;
  SourceRead read(cv::Mat& into, rtos::TimeNs& stamp_ns, const std::atomic<bool>& stop) override;
  std::string describe() const override;
  cv::Size frameSize() const override { return size_; }

 private:
  struct Impl;
  bool readNext(cv::Mat& into, rtos::TimeNs& media_ns);  // the next frame and its presentation time
  bool rewind();

  VideoReplayParams params_;
  const rtos::Clock* clock_;
  std::unique_ptr<Impl> impl_;
  std::vector<std::filesystem::path> images_;  // folder mode
  cv::Size size_;
  rtos::TimeNs frame_period_ns_ = 0;  // 1 / rate (or the file's fps): the gap after the last frame of a pass
  std::uint64_t index_ = 0;           // frames read in this pass
  std::uint64_t total_ = 0;           // frames read since open
  rtos::TimeNs t0_ = -1;              // due time of the first frame
  rtos::TimeNs pass_offset_ns_ = 0;   // start of the current pass on the media time line
  rtos::TimeNs last_media_ns_ = 0;    // presentation time of the last frame read (this pass)
  std::string description_;
};

// Validates, opens the file/folder and starts the capture thread.
Expected<std::unique_ptr<CaptureCamera>> openVideoReplayCamera(const VideoReplayParams& params,
                                                               const rtos::Clock& clock);

}  // namespace vigil::drivers
