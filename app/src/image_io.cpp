#include "vigil/app/image_io.hpp"

#include <system_error>
#include <utility>

#include <opencv2/imgcodecs.hpp>

namespace vigil::app {

Expected<cv::Mat> readImage(const std::filesystem::path& path, int imread_flags) {
  std::error_code ec;
  if (path.empty()) return makeError("no image file given");
  if (!std::filesystem::exists(path, ec)) return makeError("no such file: " + path.string());
  if (std::filesystem::is_directory(path, ec))
    return makeError("is a folder, not an image: " + path.string());
  cv::Mat image;
  try {
    image = cv::imread(path.string(), imread_flags);
  } catch (const cv::Exception& e) {
    return makeError("cannot decode image " + path.string() + ": " + e.what());
  }
  if (image.empty())
    return makeError("cannot read image (unreadable, empty or not an image): " + path.string());
  return image;
}

Expected<void> writeImage(const std::filesystem::path& path, const cv::Mat& image) {
  if (image.empty()) return makeError("nothing to write to " + path.string());
  try {
    if (!cv::imwrite(path.string(), image)) return makeError("cannot write image " + path.string());
  } catch (const cv::Exception& e) {
    return makeError("cannot write image " + path.string() + ": " + e.what());
  }
  return {};
}

Expected<void> checkOutputFile(const std::filesystem::path& file) {
  if (file.empty()) return makeError("no output file given");
  const std::filesystem::path folder =
      file.parent_path().empty() ? std::filesystem::path(".") : file.parent_path();
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec))
    return makeError("cannot write " + file.string() + ": no such folder " + folder.string());
  if (std::filesystem::is_directory(file, ec))
    return makeError("cannot write " + file.string() + ": is a folder");
  return {};
}

Expected<ImagePair> readImagePair(const std::filesystem::path& first, const std::filesystem::path& second,
                                  int imread_flags) {
  auto a = readImage(first, imread_flags);
  if (!a) return makeError(a.error().message);
  auto b = readImage(second, imread_flags);
  if (!b) return makeError(b.error().message);
  if (a->size() != b->size())
    return makeError("images differ in size: " + first.string() + " is " + sizeText(*a) + ", " +
                     second.string() + " is " + sizeText(*b));
  return ImagePair{std::move(*a), std::move(*b)};
}

std::string sizeText(const cv::Mat& image) {
  return std::to_string(image.cols) + "x" + std::to_string(image.rows);
}

}  // namespace vigil::app
