// Cuts the sim-world textures out of the real CC0 panoramas in
// shared/data/equirect-hdri-blender (run by hand: scripts/make-textures).
// Every crop is listed once here and in config/worlds/textures/PROVENANCE.md.
#include <cstdio>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace {

struct Crop {
  const char* name;
  const char* source;  // "interior" or "studio"
  cv::Rect rect;       // in the 1024x512 sRGB panorama
  cv::Size out;        // resampled size (px)
};

// Crops chosen by eye from the panoramas (x, y, w, h).
const Crop kCrops[] = {
    {"plaster", "interior", {78, 150, 30, 200}, {96, 192}},
    {"wallpaper", "interior", {175, 150, 90, 150}, {180, 300}},
    {"door", "interior", {110, 210, 48, 118}, {90, 210}},
    {"glass-door", "interior", {965, 190, 45, 170}, {90, 210}},
    {"painting", "interior", {20, 190, 56, 108}, {84, 162}},
    {"screen", "interior", {274, 219, 110, 64}, {165, 96}},
    {"wood-floor", "interior", {440, 398, 150, 40}, {300, 120}},
    {"carpet", "interior", {620, 440, 360, 70}, {360, 140}},
    {"curtain", "interior", {478, 150, 44, 200}, {66, 200}},
    {"sheer", "interior", {540, 170, 150, 160}, {150, 160}},
    {"dark-wood", "interior", {745, 165, 50, 105}, {100, 210}},
    {"fabric-yellow", "interior", {450, 320, 70, 60}, {140, 120}},
    {"fabric-green", "interior", {660, 395, 240, 45}, {240, 90}},
    {"ceiling", "interior", {300, 10, 400, 50}, {200, 100}},
    {"desk", "interior", {335, 345, 80, 60}, {160, 120}},
    {"black-curtain", "studio", {10, 200, 120, 160}, {120, 160}},
    {"grey-curtain", "studio", {700, 210, 160, 140}, {160, 140}},
    {"concrete", "studio", {450, 420, 300, 70}, {300, 140}},
    {"backdrop", "studio", {200, 230, 140, 100}, {140, 100}},
};

cv::Mat crop(const cv::Mat& src, const Crop& c) {
  cv::Mat out;
  cv::resize(src(c.rect), out, c.out, 0, 0, cv::INTER_AREA);
  return out;
}

// Bookshelf: dark-wood boards with rows of "spines", vertical strips cut from
// the other crops, so the shelf carries the photographs' colours and grain.
cv::Mat bookshelf(const std::vector<cv::Mat>& parts, const cv::Mat& wood) {
  cv::Mat out;
  cv::resize(wood, out, {200, 200}, 0, 0, cv::INTER_AREA);
  cv::RNG rng(7);
  for (int row = 0; row < 4; ++row) {
    const int y0 = row * 50 + 6;
    int x = 4;
    while (x < 192) {
      const int w = rng.uniform(4, 12);
      const int h = rng.uniform(28, 42);
      if (x + w > 196) break;
      const cv::Mat& p = parts[static_cast<std::size_t>(rng.uniform(0, static_cast<int>(parts.size())))];
      const int px = rng.uniform(0, p.cols - w);
      const int py = rng.uniform(0, p.rows - h);
      p(cv::Rect(px, py, w, h)).copyTo(out(cv::Rect(x, y0 + 42 - h, w, h)));
      x += w + rng.uniform(0, 2);
    }
  }
  return out;
}

// Person, unrolled around a 0.22 m cylinder at 1 cm/px: hair, face, shirt, trousers.
cv::Mat person(const cv::Mat& hair, const cv::Mat& shirt, const cv::Mat& trousers, const cv::Mat& skin_src) {
  cv::Mat out(170, 138, CV_8UC3);
  auto fill = [&](const cv::Mat& src, int y0, int y1) {
    cv::Mat part;
    cv::resize(src, part, {out.cols, y1 - y0}, 0, 0, cv::INTER_AREA);
    part.copyTo(out.rowRange(y0, y1));
  };
  fill(hair, 0, 8);
  cv::Mat skin;
  cv::resize(skin_src, skin, {out.cols, 14}, 0, 0, cv::INTER_AREA);
  skin.convertTo(skin, CV_8UC3, 0.5, 0.0);
  skin += cv::Scalar(70, 100, 150);  // warm skin tone over the photo's grain
  skin.copyTo(out.rowRange(8, 22));
  // The back of the head (half the turn) is hair.
  hair(cv::Rect(0, 0, 69, 14)).copyTo(out(cv::Rect(69, 8, 69, 14)));
  fill(shirt, 22, 85);
  fill(trousers, 85, 170);
  return out;
}

// Suitcase: green fabric, darker rim, a zip line.
cv::Mat suitcase(const cv::Mat& fabric) {
  cv::Mat out;
  cv::resize(fabric, out, {140, 65}, 0, 0, cv::INTER_AREA);
  out.convertTo(out, CV_8UC3, 0.8, 0.0);
  cv::rectangle(out, {0, 0, out.cols, out.rows}, cv::Scalar(25, 30, 25), 3);
  cv::line(out, {0, 10}, {out.cols, 10}, cv::Scalar(160, 160, 160), 1);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: make_textures HDRI_DIR OUT_DIR\n");
    return 2;
  }
  const std::string in = argv[1];
  const std::string out_dir = argv[2];
  const cv::Mat interior = cv::imread(in + "/interior_srgb8.png", cv::IMREAD_COLOR);
  const cv::Mat studio = cv::imread(in + "/studio_srgb8.png", cv::IMREAD_COLOR);
  if (interior.empty() || studio.empty()) {
    std::fprintf(stderr, "cannot read the sRGB panoramas in %s\n", in.c_str());
    return 1;
  }
  std::vector<std::pair<std::string, cv::Mat>> made;
  for (const Crop& c : kCrops) {
    made.emplace_back(c.name, crop(std::string(c.source) == "studio" ? studio : interior, c));
  }
  auto get = [&](const char* name) {
    for (auto& [n, m] : made)
      if (n == name) return m;
    return cv::Mat();
  };
  made.emplace_back("bookshelf", bookshelf({get("painting"), get("curtain"), get("fabric-yellow"),
                                            get("fabric-green"), get("carpet"), get("sheer"), get("screen")},
                                           get("dark-wood")));
  made.emplace_back("person",
                    person(get("black-curtain"), get("fabric-yellow"), get("desk"), get("wood-floor")));
  made.emplace_back("suitcase", suitcase(get("fabric-green")));
  const std::vector<int> png{cv::IMWRITE_PNG_COMPRESSION, 9};
  for (auto& [n, m] : made) {
    if (!cv::imwrite(out_dir + "/" + n + ".png", m, png)) {
      std::fprintf(stderr, "cannot write %s\n", n.c_str());
      return 1;
    }
  }
  return 0;
}
