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

// "WxH" of an image, for messages.
std::string sizeText(const cv::Mat& image);

}  // namespace vigil::app
