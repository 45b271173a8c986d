#pragma once
// Reading and writing images for the tools, with errors that name the file.
#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::app {

// Reads an image (cv::imread flags); a missing, unreadable or empty file is an
// error naming it.
Expected<cv::Mat> readImage(const std::filesystem::path& path, int imread_flags);

// Writes an image; the format follows the extension. Errors name the file.
Expected<void> writeImage(const std::filesystem::path& path, const cv::Mat& image);

// Whether `file` can be written: its folder exists and it is not itself a
// folder. For the outputs of long runs, checked before the run, so that a
// bad path costs one line rather than the work (vigil eval, the plots).
Expected<void> checkOutputFile(const std::filesystem::path& file);

// Two images that must be the same size (reference and live, left and
// right): errors name the file that is missing or the two sizes.
struct ImagePair {
  cv::Mat first;
  cv::Mat second;
};
Expected<ImagePair> readImagePair(const std::filesystem::path& first, const std::filesystem::path& second,
                                  int imread_flags);

// "WxH" of an image, for messages.
std::string sizeText(const cv::Mat& image);

}  // namespace vigil::app
