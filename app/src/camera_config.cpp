// Camera files (config/cameras/*.toml), read with toml++.
#include "vigil/app/camera_config.hpp"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <optional>
#include <sstream>
#include <variant>
#include <vector>

#include <toml++/toml.h>

#include "toml_reader.hpp"

namespace vigil::app {
namespace {

using detail::location;
using detail::Reader;

using detail::formatDouble;

}  // namespace

bool operator==(const CameraConfig& a, const CameraConfig& b) {
  return a.model == b.model && a.image_width == b.image_width && a.image_height == b.image_height &&
         a.panorama.width == b.panorama.width && a.panorama.height == b.panorama.height &&
         a.panorama.elevation_top_deg == b.panorama.elevation_top_deg &&
         a.panorama.elevation_bottom_deg == b.panorama.elevation_bottom_deg;
}

Expected<CameraConfig> parseCameraConfig(std::string_view toml_text, std::string_view source_name) {
  auto parsed = detail::parseToml(toml_text, source_name);
  if (!parsed) return parsed.error();
  const toml::table& root = *parsed;

  Reader rd(source_name);
  CameraConfig cfg;
  rd.checkKeys(root, "", {"camera", "panorama"});
  const toml::table* cam = rd.table(root, "", "camera", true);
  if (rd.failed()) return rd.error();

  rd.checkKeys(*cam, "camera", {"model", "image_width", "image_height", "mirror", "equirect"});
  const std::string model = rd.string(*cam, "camera", "model");
  cfg.image_width = rd.integer(*cam, "camera", "image_width", 8);
  cfg.image_height = rd.integer(*cam, "camera", "image_height", 8);
  if (rd.failed()) return rd.error();

  if (model == "catadioptric") {
    if (cam->get("equirect") != nullptr)
      rd.fail(cam->get("equirect")->source(), "[camera.equirect] given but camera.model is \"catadioptric\"");
    const toml::table* m = rd.table(*cam, "camera", "mirror", true);
    if (rd.failed()) return rd.error();
    const std::string_view p = "camera.mirror";
    rd.checkKeys(*m, p,
                 {"cx", "cy", "r_inner", "r_outer", "elevation_inner_deg", "elevation_outer_deg",
                  "forward_angle_deg", "flip", "radius_poly"});
    dsp::CatadioptricModel c;
    c.cx_px = rd.number(*m, p, "cx");
    c.cy_px = rd.number(*m, p, "cy");
    c.r_inner_px = rd.number(*m, p, "r_inner");
    c.r_outer_px = rd.number(*m, p, "r_outer");
    c.elevation_inner_deg = rd.number(*m, p, "elevation_inner_deg");
    c.elevation_outer_deg = rd.number(*m, p, "elevation_outer_deg");
    c.forward_angle_deg = rd.number(*m, p, "forward_angle_deg");
    c.flip = rd.boolean(*m, p, "flip");
    c.radius_poly = rd.numbers(*m, p, "radius_poly");
    if (rd.failed()) return rd.error();
    if (auto ok = dsp::validate(dsp::CameraModel{c}, cv::Size(cfg.image_width, cfg.image_height)); !ok)
      rd.fail(m->source(), "[camera.mirror]: " + ok.error().message);
    cfg.model = c;
  } else if (model == "equirectangular") {
    if (cam->get("mirror") != nullptr)
      rd.fail(cam->get("mirror")->source(), "[camera.mirror] given but camera.model is \"equirectangular\"");
    dsp::EquirectModel e;
    if (const toml::table* q = rd.table(*cam, "camera", "equirect", false)) {
      const std::string_view p = "camera.equirect";
      rd.checkKeys(
          *q, p,
          {"forward_column_frac", "azimuth_increases_right", "elevation_top_deg", "elevation_bottom_deg"});
      e.forward_column_frac = rd.number(*q, p, "forward_column_frac", e.forward_column_frac);
      e.azimuth_increases_right = rd.boolean(*q, p, "azimuth_increases_right", e.azimuth_increases_right);
      e.elevation_top_deg = rd.number(*q, p, "elevation_top_deg", e.elevation_top_deg);
      e.elevation_bottom_deg = rd.number(*q, p, "elevation_bottom_deg", e.elevation_bottom_deg);
      if (rd.failed()) return rd.error();
      if (auto ok = dsp::validate(e); !ok) rd.fail(q->source(), "[camera.equirect]: " + ok.error().message);
    }
    cfg.model = e;
  } else if (!rd.failed()) {
    rd.fail(rd.regionOf(*cam, "model"),
            "camera.model must be \"catadioptric\" or \"equirectangular\" (got \"" + model + "\")");
  }
  if (rd.failed()) return rd.error();

  if (const toml::table* pano = rd.table(root, "", "panorama", false)) {
    const std::string_view p = "panorama";
    rd.checkKeys(*pano, p, {"width", "height", "elevation_top_deg", "elevation_bottom_deg"});
    dsp::PanoramaSpec s;
    s.width = rd.integer(*pano, p, "width", 8, s.width);
    s.height = rd.integer(*pano, p, "height", 1, s.height);
    s.elevation_top_deg = rd.number(*pano, p, "elevation_top_deg", s.elevation_top_deg);
    s.elevation_bottom_deg = rd.number(*pano, p, "elevation_bottom_deg", s.elevation_bottom_deg);
    if (!rd.failed() && !(s.elevation_top_deg > s.elevation_bottom_deg))
      rd.fail(rd.regionOf(*pano, "elevation_top_deg"),
              "panorama.elevation_top_deg must exceed panorama.elevation_bottom_deg");
    if (!rd.failed() && (std::abs(s.elevation_top_deg) > 90.0 || std::abs(s.elevation_bottom_deg) > 90.0))
      rd.fail(pano->source(), "[panorama]: elevations must lie in [-90, 90] deg");
    cfg.panorama = s;
  }
  if (rd.failed()) return rd.error();
  return cfg;
}

Expected<CameraConfig> loadCameraConfig(const std::filesystem::path& path) {
  auto text = detail::readConfigText(path, "camera file");
  if (!text) return text.error();
  return parseCameraConfig(*text, path.string());
}

std::string formatCameraConfig(const CameraConfig& config) {
  std::ostringstream o;
  o << "# Vigil camera file (see app/include/vigil/app/camera_config.hpp).\n";
  o << "[camera]\n";
  if (const auto* c = std::get_if<dsp::CatadioptricModel>(&config.model)) {
    o << "model = \"catadioptric\"\n";
    o << "image_width = " << config.image_width << "\n";
    o << "image_height = " << config.image_height << "\n\n";
    o << "[camera.mirror]\n";
    o << "cx = " << formatDouble(c->cx_px) << "  # px\n";
    o << "cy = " << formatDouble(c->cy_px) << "  # px\n";
    o << "r_inner = " << formatDouble(c->r_inner_px) << "  # px\n";
    o << "r_outer = " << formatDouble(c->r_outer_px) << "  # px\n";
    o << "elevation_inner_deg = " << formatDouble(c->elevation_inner_deg) << "\n";
    o << "elevation_outer_deg = " << formatDouble(c->elevation_outer_deg) << "\n";
    o << "forward_angle_deg = " << formatDouble(c->forward_angle_deg) << "\n";
    o << "flip = " << (c->flip ? "true" : "false") << "\n";
    if (!c->radius_poly.empty()) {
      o << "radius_poly = [";
      for (std::size_t i = 0; i < c->radius_poly.size(); ++i)
        o << (i ? ", " : "") << formatDouble(c->radius_poly[i]);
      o << "]\n";
    }
  } else {
    const auto& e = std::get<dsp::EquirectModel>(config.model);
    o << "model = \"equirectangular\"\n";
    o << "image_width = " << config.image_width << "\n";
    o << "image_height = " << config.image_height << "\n\n";
    o << "[camera.equirect]\n";
    o << "forward_column_frac = " << formatDouble(e.forward_column_frac) << "\n";
    o << "azimuth_increases_right = " << (e.azimuth_increases_right ? "true" : "false") << "\n";
    o << "elevation_top_deg = " << formatDouble(e.elevation_top_deg) << "\n";
    o << "elevation_bottom_deg = " << formatDouble(e.elevation_bottom_deg) << "\n";
  }
  o << "\n[panorama]\n";
  o << "width = " << config.panorama.width << "\n";
  o << "height = " << config.panorama.height << "\n";
  o << "elevation_top_deg = " << formatDouble(config.panorama.elevation_top_deg) << "\n";
  o << "elevation_bottom_deg = " << formatDouble(config.panorama.elevation_bottom_deg) << "\n";
  return o.str();
}

}  // namespace vigil::app
