#include <algorithm>

#include <opencv2/imgcodecs.hpp>

#include "vigil/drivers/camera.hpp"

namespace vigil::drivers {

Expected<ImageReplayCamera> ImageReplayCamera::open(const std::vector<std::filesystem::path>& files,
                                                    const rtos::Clock& clock, bool loop) {
  if (files.empty()) return makeError("image replay: no images given");
  std::vector<cv::Mat> images;
  images.reserve(files.size());
  for (const auto& f : files) {
    cv::Mat img = cv::imread(f.string(), cv::IMREAD_COLOR);
    if (img.empty()) return makeError("image replay: cannot read image " + f.string());
    if (!images.empty() && img.size() != images.front().size())
      return makeError("image replay: " + f.string() + " differs in size from the first image");
    images.push_back(std::move(img));
  }
  std::string description = "image replay of " + std::to_string(files.size()) + " images from " +
                            files.front().parent_path().string();
  return ImageReplayCamera(std::move(images), std::move(description), clock, loop);
}

Expected<ImageReplayCamera> ImageReplayCamera::openFolder(const std::filesystem::path& folder,
                                                          const rtos::Clock& clock, bool loop) {
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec))
    return makeError("image replay: not a folder: " + folder.string());
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
    const auto ext = entry.path().extension().string();
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return open(files, clock, loop);
}

GrabStatus ImageReplayCamera::grab(CameraFrame& frame) {
  if (next_ >= images_.size()) {
    if (!loop_) return GrabStatus::kEndOfStream;
    next_ = 0;
  }
  // Shares the decoded buffer: no copy, no allocation.
  frame.image = images_[next_++];
  frame.capture_time_ns = clock_->now();
  frame.sequence = sequence_++;
  return GrabStatus::kOk;
}

std::string ImageReplayCamera::describe() const {
  return description_;
}

}  // namespace vigil::drivers
