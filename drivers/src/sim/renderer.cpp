// Ray casting in a 2.5-D world (see renderer.hpp).
#include "vigil/drivers/sim/renderer.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace vigil::drivers::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
constexpr int kMaxHits = 12;  // per azimuth bin, nearest first
constexpr int kRawBins = 4096;  // 0.09 deg: below the raw image's azimuth resolution
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr int kNoiseSide = 64;  // detail table, texels
constexpr float kNoiseTexelsPerM = 4.0f;
// Fixed key light (unit, horizontal) shading the vertical faces differently.
constexpr double kLightX = 0.6;
constexpr double kLightY = 0.8;

struct Hit {
  float t_in;   // horizontal distance where the ray enters the footprint
  float t_out;  // and leaves it (t_in for planes)
  float u_m;    // texture coordinate along the surface at entry
  float shade;
  int prim;
};

struct Bin {
  int count;
  float limit;  // entry of the nearest floor-to-ceiling occluder
  std::array<Hit, kMaxHits> hits;
};

struct Prim {
  ShapeKind kind = ShapeKind::kBox;
  double ax = 0, ay = 0, bx = 0, by = 0;  // plane endpoints; centre in (ax, ay)
  double cos_yaw = 1, sin_yaw = 0, yaw = 0;
  double hx = 0, hy = 0, radius = 0;
  double bound_x = 0, bound_y = 0, bound_r = 0;  // bounding circle, for angular culling
  float z0 = 0, z1 = 0;
  bool full_height = false;
  bool anomaly = false;
  int tex = 0;
  float gain = 1.0f;  // per-surface seeded brightness
  float noise_du = 0, noise_dv = 0;
};

// Flat, pointer-only levels: the per-pixel lookup chases no cv::Mat fields.
struct MipLevel {
  const std::uint8_t* data = nullptr;
  std::size_t step = 0;
  float tpm_u = 1, tpm_v = 1;  // texels per metre
  int mask_u = 0, mask_v = 0;
};

constexpr int kMaxLevels = 16;

struct MipTexture {
  std::vector<cv::Mat> images;  // owns the pixels
  std::array<MipLevel, kMaxLevels> levels;
  int count = 0;
};

// Pixels of one render target with their fixed directions.
struct Rays {
  struct Ray {
    int pixel;      // offset in the target image (pixels)
    int bin;        // azimuth bin
    float tan_el;
    float foot;       // angular pixel size (rad), vertical surfaces
    float foot_flat;  // ... on floor, ceiling and tops (grazing)
  };
  std::vector<Ray> rays;  // while building; finish() moves them into px and foot_flat
  // What shading reads per pixel, in shading order (24 bytes: the stream is
  // the bulk of the frame's memory traffic).
  struct Px {
    std::uint32_t pixel;
    std::uint16_t bin;
    std::uint8_t flat_lvl;  // mip level of the floor or ceiling texture at t_end
    std::uint8_t pad;
    float tan_el;
    float t_end;  // where the ray meets the floor or ceiling; infinity when level
    float foot;
    float gain;   // vignetting (raw), else 1
  };
  std::vector<Px> px;
  std::vector<float> foot_flat;  // per px; read only for tops and undersides
  int bins = 0;
  std::vector<double> cos_az, sin_az;  // robot-relative bin directions
  cv::Size size;
  int key_a = 0, key_b = 0;       // what it was built for
  double key_c = 0, key_d = 0;

  void setBins(int n) {
    bins = n;
    cos_az.resize(static_cast<std::size_t>(n));
    sin_az.resize(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) {
      const double a = 2.0 * kPi * k / n;
      cos_az[static_cast<std::size_t>(k)] = std::cos(a);
      sin_az[static_cast<std::size_t>(k)] = std::sin(a);
    }
  }
  int binOf(double az_rad) const {
    const long k = std::lround(az_rad / (2.0 * kPi) * bins);
    return static_cast<int>(((k % bins) + bins) % bins);
  }
  void add(int pixel, double az_rad, double el_rad, double foot) {
    const double s = std::max(std::abs(std::sin(el_rad)), 0.15);
    rays.push_back({pixel, binOf(az_rad), static_cast<float>(std::tan(el_rad)), static_cast<float>(foot),
                    static_cast<float>(foot / s)});
  }
};

std::uint64_t mix(std::uint64_t x) {  // splitmix64 finaliser
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

inline int floorLog2(float x) {
  return static_cast<int>((std::bit_cast<std::uint32_t>(x) >> 23) & 0xFF) - 127;
}

inline int mipLevel(const MipTexture& t, float foot_m) {
  const float texels = foot_m * t.levels[0].tpm_u;
  const int lvl = texels > 1.0f ? floorLog2(texels) : 0;
  return std::min(lvl, t.count - 1);
}

inline const std::uint8_t* texelAt(const MipLevel& l, float u_m, float v_m) {
  // Truncation, not floor: a one-texel seam at 0 is invisible and floor is a libm call here.
  const int iu = static_cast<int>(u_m * l.tpm_u) & l.mask_u;
  const int iv = static_cast<int>(v_m * l.tpm_v) & l.mask_v;
  return l.data + static_cast<std::size_t>(iv) * l.step + 3 * iu;
}

inline const std::uint8_t* sampleTexture(const MipTexture& t, float u_m, float v_m, float foot_m) {
  return texelAt(t.levels[static_cast<std::size_t>(mipLevel(t, foot_m))], u_m, v_m);
}

// What the per-pixel resolve reads of a primitive, packed (one cache line for a few).
struct Surface {
  float z0, z1;
  float gain;
  float noise_du, noise_dv;
  bool anomaly;
  const MipTexture* tex;
};

// sat(texel * gain + 0.5f) for texel in 0..255 and gain >= 0, branch-free:
// the caller caps the gain at 256 (any texel >= 1 saturates there already,
// texel 0 stays 0), so the product fits an int and min() is a cmov.
inline std::uint8_t satCapped(float texel, float capped_gain) {
  return static_cast<std::uint8_t>(std::min(static_cast<int>(texel * capped_gain + 0.5f), 255));
}

}  // namespace

struct WorldRenderer::Impl {
  World world;
  dsp::CatadioptricModel model;
  cv::Size raw_size;
  Scenario scenario;
  std::vector<MipTexture> textures;
  std::vector<Prim> statics;
  std::vector<Prim> prims;  // statics + this frame's dynamic objects
  std::vector<Surface> surfaces;  // per prim, what shading reads
  std::vector<float> detail;  // kNoiseSide^2 multiplicative surface detail
  std::vector<Bin> bins;
  std::vector<double> dir_x, dir_y;
  std::vector<float> fdir_x, fdir_y;  // the same, as shading uses them
  Rays raw_rays, pano_rays, equi_rays;
  // The shaded raw frame: the mount and the camera's reflection are painted
  // once; every frame rewrites the whole ring, so no per-frame background copy.
  cv::Mat raw_frame;
  std::vector<std::int8_t> noise;  // sensor noise bank, offset per frame
  std::vector<std::uint8_t> jpeg;
  double agc_gain = 1.0;
  Prim suitcase, person;

  void buildTextures() {
    for (const Texture& t : world.textures) {
      MipTexture m;
      cv::Mat img = t.image;
      while (m.count < kMaxLevels) {
        MipLevel& l = m.levels[static_cast<std::size_t>(m.count++)];
        m.images.push_back(img);
        l.data = img.data;
        l.step = img.step[0];
        l.tpm_u = static_cast<float>(img.cols / t.width_m);
        l.tpm_v = static_cast<float>(img.rows / t.height_m);
        l.mask_u = img.cols - 1;
        l.mask_v = img.rows - 1;
        if (img.cols < 2 || img.rows < 2) break;
        cv::Mat next;
        cv::pyrDown(img, next);
        img = next;
      }
      textures.push_back(std::move(m));
    }
  }

  Prim fromShape(const Shape& s) const {
    Prim p;
    p.kind = s.kind;
    p.z0 = static_cast<float>(s.z_min_m);
    p.z1 = static_cast<float>(s.z_max_m);
    p.full_height = s.z_min_m <= 0.0 && s.z_max_m >= world.ceiling_height_m;
    p.tex = s.texture;
    switch (s.kind) {
      case ShapeKind::kPlane:
        p.ax = s.from.x_m;
        p.ay = s.from.y_m;
        p.bx = s.to.x_m;
        p.by = s.to.y_m;
        p.bound_x = 0.5 * (p.ax + p.bx);
        p.bound_y = 0.5 * (p.ay + p.by);
        p.bound_r = 0.5 * std::hypot(p.bx - p.ax, p.by - p.ay);
        break;
      case ShapeKind::kBox:
        p.ax = p.bound_x = s.centre.x_m;
        p.ay = p.bound_y = s.centre.y_m;
        p.yaw = s.yaw_rad;
        p.cos_yaw = std::cos(s.yaw_rad);
        p.sin_yaw = std::sin(s.yaw_rad);
        p.hx = 0.5 * s.size_x_m;
        p.hy = 0.5 * s.size_y_m;
        p.bound_r = std::hypot(p.hx, p.hy);
        break;
      case ShapeKind::kCylinder:
        p.ax = p.bound_x = s.centre.x_m;
        p.ay = p.bound_y = s.centre.y_m;
        p.yaw = s.yaw_rad;
        p.radius = p.bound_r = s.radius_m;
        break;
    }
    return p;
  }

  void seedSurfaces() {
    // Per-surface brightness and detail phase, from the seed and the index.
    for (std::size_t i = 0; i < statics.size(); ++i) {
      const std::uint64_t h = mix(scenario.seed * 1000003ull + i);
      statics[i].gain = 0.92f + 0.16f * static_cast<float>(h & 0xFFFF) / 65535.0f;
      statics[i].noise_du = static_cast<float>((h >> 16) & 0xFFF) / 64.0f;
      statics[i].noise_dv = static_cast<float>((h >> 28) & 0xFFF) / 64.0f;
    }
    // Periodic low-amplitude detail: random integer-frequency sinusoids.
    detail.assign(kNoiseSide * kNoiseSide, 1.0f);
    cv::RNG rng(mix(scenario.seed ^ 0xD37A11ull));
    for (int k = 0; k < 10; ++k) {
      const int fu = rng.uniform(1, 6);
      const int fv = rng.uniform(-5, 6);
      const double phase = rng.uniform(0.0, 2.0 * kPi);
      const double amp = 0.025 / (1.0 + 0.3 * (fu + std::abs(fv)));
      for (int v = 0; v < kNoiseSide; ++v)
        for (int u = 0; u < kNoiseSide; ++u)
          detail[static_cast<std::size_t>(v * kNoiseSide + u)] +=
              static_cast<float>(amp * std::sin(2.0 * kPi * (fu * u + fv * v) / kNoiseSide + phase));
    }
    // Sensor noise bank: twice the frame, read at a per-frame offset.
    const std::size_t n = static_cast<std::size_t>(raw_size.area()) * 3;
    noise.resize(2 * n);
    cv::Mat bank(1, static_cast<int>(noise.size()), CV_32F);
    rng.fill(bank, cv::RNG::NORMAL, 0.0, 1.0);
    const double sigma = scenario.effects.noise_sigma;
    const float* g = bank.ptr<float>();
    for (std::size_t i = 0; i < noise.size(); ++i)
      noise[i] = static_cast<std::int8_t>(std::clamp(std::lround(sigma * g[i]), -127L, 127L));
  }

  void buildRawRays() {
    const auto& m = model;
    raw_rays.setBins(kRawBins);
    raw_rays.size = raw_size;
    // Invert the radius law through a dense monotonic table.
    constexpr int kSteps = 8192;
    std::vector<double> radius(kSteps + 1);
    for (int i = 0; i <= kSteps; ++i)
      radius[static_cast<std::size_t>(i)] = dsp::radiusAtElevation(
          m, m.elevation_inner_deg + (m.elevation_outer_deg - m.elevation_inner_deg) * i / kSteps);
    const bool increasing = radius.back() > radius.front();
    auto elevationAt = [&](double r) {
      auto it = increasing ? std::lower_bound(radius.begin(), radius.end(), r)
                           : std::lower_bound(radius.begin(), radius.end(), r, std::greater<>());
      const std::size_t i = std::clamp<std::size_t>(static_cast<std::size_t>(it - radius.begin()), 1, kSteps);
      const double f = (r - radius[i - 1]) / (radius[i] - radius[i - 1]);
      return m.elevation_inner_deg +
             (m.elevation_outer_deg - m.elevation_inner_deg) * (static_cast<double>(i) - 1.0 + f) / kSteps;
    };
    raw_frame.create(raw_size, CV_8UC3);
    raw_frame.setTo(cv::Scalar(48, 48, 46));  // the mount around the mirror
    const double corner = std::hypot(raw_size.width, raw_size.height) * 0.5;
    std::vector<float> vignette;  // per raw ray
    for (int y = 0; y < raw_size.height; ++y) {
      for (int x = 0; x < raw_size.width; ++x) {
        const double dx = x - m.cx_px;
        const double dy = m.cy_px - y;
        const double r = std::hypot(dx, dy);
        if (r < m.r_inner_px) {
          raw_frame.at<cv::Vec3b>(y, x) = cv::Vec3b(14, 14, 16);  // the camera's own reflection
          continue;
        }
        if (r > m.r_outer_px) continue;
        const double a_deg = std::atan2(dy, dx) / kDegToRad;
        const double az_deg = m.flip ? m.forward_angle_deg - a_deg : a_deg - m.forward_angle_deg;
        const double el_deg = elevationAt(r);
        const double del_dr = std::abs(elevationAt(r + 0.5) - elevationAt(r - 0.5)) * kDegToRad;
        const double foot = std::max(del_dr, 1.0 / std::max(r, 1.0));
        raw_rays.add(y * raw_size.width + x, az_deg * kDegToRad, el_deg * kDegToRad, foot);
        // Lens vignetting, cos^4 of the field angle, scaled to `vignetting` at the corner.
        const double q = std::hypot(x - raw_size.width * 0.5, y - raw_size.height * 0.5) / corner;
        const double c4 = std::pow(1.0 / (1.0 + q * q), 2.0);
        vignette.push_back(static_cast<float>(1.0 - scenario.effects.vignetting * (1.0 - c4) / 0.75));
      }
    }
    // Shade in 16x16 tiles: neighbouring rays share bins and texels, and the
    // writes stay local (~30% faster than raster order).
    std::vector<std::size_t> order(raw_rays.rays.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    const int w = raw_size.width;
    auto tile = [w](int pixel) { return ((pixel / w) / 16) * 4096 + (pixel % w) / 16; };
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return tile(raw_rays.rays[a].pixel) < tile(raw_rays.rays[b].pixel);
    });
    std::vector<Rays::Ray> rays(order.size());
    std::vector<float> vig(order.size());
    for (std::size_t i = 0; i < order.size(); ++i) {
      rays[i] = raw_rays.rays[order[i]];
      vig[i] = vignette[order[i]];
    }
    raw_rays.rays = std::move(rays);
    finish(raw_rays, &vig);
  }

  // Fills what of each ray depends on the fixed geometry only: the floor or
  // ceiling distance and the mip level of that texture there.
  // gains: per ray (vignetting), or null for 1.
  void finish(Rays& r, const std::vector<float>* gains) const {
    CV_Assert(r.bins <= 65536);
    const float cam = static_cast<float>(kCameraHeightM);
    const float ceil_h = static_cast<float>(world.ceiling_height_m);
    const MipTexture& floor_tex = textures[static_cast<std::size_t>(world.floor_texture)];
    const MipTexture& ceil_tex = textures[static_cast<std::size_t>(world.ceiling_texture)];
    r.px.resize(r.rays.size());
    r.foot_flat.resize(r.rays.size());
    for (std::size_t i = 0; i < r.rays.size(); ++i) {
      const Rays::Ray& ray = r.rays[i];
      const float te = ray.tan_el;
      const float t_end = te < 0.0f ? cam / -te : (te > 0.0f ? (ceil_h - cam) / te : kInf);
      const int lvl = t_end < kInf ? mipLevel(te < 0.0f ? floor_tex : ceil_tex, t_end * ray.foot_flat) : 0;
      r.px[i] = {static_cast<std::uint32_t>(ray.pixel), static_cast<std::uint16_t>(ray.bin),
                 static_cast<std::uint8_t>(lvl), 0, te, t_end, ray.foot, gains != nullptr ? (*gains)[i] : 1.0f};
      r.foot_flat[i] = ray.foot_flat;
    }
    r.rays.clear();
    r.rays.shrink_to_fit();
  }

  void preparePanorama(const dsp::PanoramaSpec& spec) {
    Rays& r = pano_rays;
    if (r.bins == spec.width && r.key_a == spec.height && r.key_c == spec.elevation_top_deg &&
        r.key_d == spec.elevation_bottom_deg)
      return;
    r = Rays{};
    r.setBins(spec.width);
    r.size = {spec.width, spec.height};
    r.key_a = spec.height;
    r.key_c = spec.elevation_top_deg;
    r.key_d = spec.elevation_bottom_deg;
    const double foot = spec.degreesPerColumn() * kDegToRad;
    for (int v = 0; v < spec.height; ++v)
      for (int u = 0; u < spec.width; ++u)
        r.add(v * spec.width + u, spec.azimuthDeg(u) * kDegToRad, spec.elevationDeg(v) * kDegToRad, foot);
    finish(r, nullptr);
  }

  void prepareEquirect(cv::Size size) {
    Rays& r = equi_rays;
    if (r.size == size && r.bins == 2 * size.width) return;
    r = Rays{};
    r.setBins(2 * size.width);
    r.size = size;
    const double foot = 2.0 * kPi / size.width;
    for (int y = 0; y < size.height; ++y) {
      const double el = std::clamp(90.0 - (y + 0.5) * 180.0 / size.height, -89.5, 89.5);
      for (int x = 0; x < size.width; ++x) {
        const double az = 360.0 * (0.5 - (x + 0.5) / size.width);  // to the left; centre column ahead
        r.add(y * size.width + x, az * kDegToRad, el * kDegToRad, foot);
      }
    }
    finish(r, nullptr);
  }

  void placeDynamics(double t_s) {
    prims = statics;
    if (scenario.suitcase) {
      Shape s;
      s.kind = ShapeKind::kBox;
      s.centre = world.suitcase.centre;
      s.size_x_m = world.suitcase.size_x_m;
      s.size_y_m = world.suitcase.size_y_m;
      s.yaw_rad = world.suitcase.yaw_rad;
      s.z_max_m = world.suitcase.height_m;
      s.texture = world.suitcase.texture;
      Prim p = fromShape(s);
      p.anomaly = true;
      prims.push_back(p);
    }
    if (scenario.person && !world.person.path.empty()) {
      Shape s;
      s.kind = ShapeKind::kCylinder;
      s.centre = personPosition(world.person, t_s);
      const Point2 ahead = personPosition(world.person, t_s + 0.1);
      // The texture's front (face) looks where the person walks.
      s.yaw_rad = std::atan2(ahead.y_m - s.centre.y_m, ahead.x_m - s.centre.x_m) - 0.25 * kPi;
      s.radius_m = world.person.radius_m;
      s.z_max_m = world.person.height_m;
      s.texture = world.person.texture;
      Prim p = fromShape(s);
      p.anomaly = true;
      prims.push_back(p);
    }
    surfaces.resize(prims.size());
    for (std::size_t i = 0; i < prims.size(); ++i) {
      const Prim& p = prims[i];
      surfaces[i] = {p.z0, p.z1, p.gain, p.noise_du, p.noise_dv, p.anomaly, &textures[static_cast<std::size_t>(p.tex)]};
    }
  }

  static bool intersect(const Prim& p, double ox, double oy, double dx, double dy, Hit& h) {
    switch (p.kind) {
      case ShapeKind::kPlane: {
        const double ex = p.bx - p.ax;
        const double ey = p.by - p.ay;
        const double denom = dx * ey - dy * ex;
        if (std::abs(denom) < 1e-12) return false;
        const double wx = p.ax - ox;
        const double wy = p.ay - oy;
        const double t = (wx * ey - wy * ex) / denom;
        const double s = (wx * dy - wy * dx) / denom;
        if (t <= 1e-4 || s < 0.0 || s > 1.0) return false;
        const double len = std::hypot(ex, ey);
        h.t_in = h.t_out = static_cast<float>(t);
        h.u_m = static_cast<float>(s * len);
        h.shade = static_cast<float>(0.75 + 0.25 * std::abs((-ey * kLightX + ex * kLightY) / len));
        return true;
      }
      case ShapeKind::kBox: {
        const double rx = ox - p.ax;
        const double ry = oy - p.ay;
        const double lx = p.cos_yaw * rx + p.sin_yaw * ry;
        const double ly = -p.sin_yaw * rx + p.cos_yaw * ry;
        const double ldx = p.cos_yaw * dx + p.sin_yaw * dy;
        const double ldy = -p.sin_yaw * dx + p.cos_yaw * dy;
        double tn = -1e30, tf = 1e30;
        int face = -1;
        // Faces: 0 = -y, 1 = +x, 2 = +y, 3 = -x (counter-clockwise perimeter order).
        if (std::abs(ldx) < 1e-12) {
          if (std::abs(lx) > p.hx) return false;
        } else {
          const double t1 = (-p.hx - lx) / ldx;
          const double t2 = (p.hx - lx) / ldx;
          tn = std::min(t1, t2);
          tf = std::max(t1, t2);
          face = ldx > 0 ? 3 : 1;
        }
        if (std::abs(ldy) < 1e-12) {
          if (std::abs(ly) > p.hy) return false;
        } else {
          const double t1 = (-p.hy - ly) / ldy;
          const double t2 = (p.hy - ly) / ldy;
          if (std::min(t1, t2) > tn) {
            tn = std::min(t1, t2);
            face = ldy > 0 ? 0 : 2;
          }
          tf = std::min(tf, std::max(t1, t2));
        }
        if (tn > tf || tn <= 1e-4 || face < 0) return false;  // miss, or the camera inside
        const double px = lx + tn * ldx;
        const double py = ly + tn * ldy;
        double u = 0, nx = 0, ny = 0;
        switch (face) {
          case 0: u = px + p.hx; ny = -1; break;
          case 1: u = 2 * p.hx + py + p.hy; nx = 1; break;
          case 2: u = 2 * p.hx + 2 * p.hy + p.hx - px; ny = 1; break;
          default: u = 4 * p.hx + 2 * p.hy + p.hy - py; nx = -1; break;
        }
        const double wnx = p.cos_yaw * nx - p.sin_yaw * ny;
        const double wny = p.sin_yaw * nx + p.cos_yaw * ny;
        h.t_in = static_cast<float>(tn);
        h.t_out = static_cast<float>(tf);
        h.u_m = static_cast<float>(u);
        h.shade = static_cast<float>(0.72 + 0.28 * std::max(0.0, wnx * kLightX + wny * kLightY));
        return true;
      }
      case ShapeKind::kCylinder: {
        const double wx = ox - p.ax;
        const double wy = oy - p.ay;
        const double b = wx * dx + wy * dy;
        const double c = wx * wx + wy * wy - p.radius * p.radius;
        const double disc = b * b - c;
        if (disc < 0.0) return false;
        const double sq = std::sqrt(disc);
        const double t0 = -b - sq;
        if (t0 <= 1e-4) return false;
        const double nx = (wx + t0 * dx) / p.radius;
        const double ny = (wy + t0 * dy) / p.radius;
        double a = std::atan2(ny, nx) - p.yaw;
        a -= 2.0 * kPi * std::floor(a / (2.0 * kPi));
        h.t_in = static_cast<float>(t0);
        h.t_out = static_cast<float>(-b + sq);
        h.u_m = static_cast<float>(a * p.radius);
        h.shade = static_cast<float>(0.72 + 0.28 * std::max(0.0, nx * kLightX + ny * kLightY));
        return true;
      }
    }
    return false;
  }

  static void insert(Bin& bin, const Hit& h, bool full_height) {
    if (h.t_in >= bin.limit) return;
    int pos = bin.count;
    while (pos > 0 && bin.hits[static_cast<std::size_t>(pos - 1)].t_in > h.t_in) --pos;
    if (pos >= kMaxHits) return;
    const int last = std::min(bin.count, kMaxHits - 1);
    for (int i = last; i > pos; --i) bin.hits[static_cast<std::size_t>(i)] = bin.hits[static_cast<std::size_t>(i - 1)];
    bin.hits[static_cast<std::size_t>(pos)] = h;
    bin.count = last + 1;
    if (full_height) {  // nothing behind it can be seen
      bin.limit = h.t_in;
      bin.count = pos + 1;
    }
  }

  void castBins(const Rays& rays, const Pose2D& pose) {
    const int n = rays.bins;
    bins.resize(static_cast<std::size_t>(n));
    dir_x.resize(static_cast<std::size_t>(n));
    dir_y.resize(static_cast<std::size_t>(n));
    fdir_x.resize(static_cast<std::size_t>(n));
    fdir_y.resize(static_cast<std::size_t>(n));
    const double ch = std::cos(pose.heading_rad);
    const double sh = std::sin(pose.heading_rad);
    for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
      bins[k].count = 0;
      bins[k].limit = kInf;
      dir_x[k] = ch * rays.cos_az[k] - sh * rays.sin_az[k];
      dir_y[k] = sh * rays.cos_az[k] + ch * rays.sin_az[k];
      fdir_x[k] = static_cast<float>(dir_x[k]);
      fdir_y[k] = static_cast<float>(dir_y[k]);
    }
    const double bin_rad = 2.0 * kPi / n;
    for (std::size_t i = 0; i < prims.size(); ++i) {
      const Prim& p = prims[i];
      const double ddx = p.bound_x - pose.x_m;
      const double ddy = p.bound_y - pose.y_m;
      const double d = std::hypot(ddx, ddy);
      long k0 = 0, k1 = n - 1;
      if (d > p.bound_r + 1e-3) {
        const double centre = std::atan2(ddy, ddx) - pose.heading_rad;
        const double half = std::asin(p.bound_r / d);
        k0 = static_cast<long>(std::floor((centre - half) / bin_rad));
        k1 = static_cast<long>(std::ceil((centre + half) / bin_rad));
      }
      Hit h{};
      h.prim = static_cast<int>(i);
      for (long k = k0; k <= k1; ++k) {
        const auto b = static_cast<std::size_t>(((k % n) + n) % n);
        if (intersect(p, pose.x_m, pose.y_m, dir_x[b], dir_y[b], h)) insert(bins[b], h, p.full_height);
      }
    }
  }

  // Shades every ray of `rays` into `out` (CV_8UC3); `mask` optional.
  // gains: apply the rays' own gains (vignetting) times `extra_gain`.
  // Returns the mean green level before those, for the auto gain.
  double shade(const Rays& rays, const Pose2D& pose, cv::Mat& out, cv::Mat* mask, bool gains, float extra_gain) {
    if (mask != nullptr) return gains ? shadeAll<true, true>(rays, pose, out, mask, extra_gain)
                                      : shadeAll<true, false>(rays, pose, out, mask, extra_gain);
    return gains ? shadeAll<false, true>(rays, pose, out, mask, extra_gain)
                 : shadeAll<false, false>(rays, pose, out, mask, extra_gain);
  }

  template <bool kMask, bool kGains>
  double shadeAll(const Rays& rays, const Pose2D& pose, cv::Mat& out, cv::Mat* mask, float extra_gain) {
    const float cam = static_cast<float>(kCameraHeightM);
    const float ox = static_cast<float>(pose.x_m);
    const float oy = static_cast<float>(pose.y_m);
    const float light = static_cast<float>(scenario.light_gain);
    const bool lamp_off = scenario.lamp_off;
    const LampRegion& lamp = world.lamp;
    const float lamp_edge = static_cast<float>(std::max(lamp.edge_m, 1e-3));
    const float lamp_x0 = static_cast<float>(lamp.min.x_m), lamp_x1 = static_cast<float>(lamp.max.x_m);
    const float lamp_y0 = static_cast<float>(lamp.min.y_m), lamp_y1 = static_cast<float>(lamp.max.y_m);
    const float lamp_gain = static_cast<float>(lamp.off_gain);
    const MipTexture& floor_tex = textures[static_cast<std::size_t>(world.floor_texture)];
    const MipTexture& ceil_tex = textures[static_cast<std::size_t>(world.ceiling_texture)];
    const float* detail_data = detail.data();
    const Bin* bin_data = bins.data();
    const float* fdx = fdir_x.data();
    const float* fdy = fdir_y.data();
    const Surface* surf = surfaces.data();
    std::uint8_t* out_data = out.data;
    std::uint8_t* mask_data = kMask ? mask->data : nullptr;
    const Rays::Px* ray_data = rays.px.data();
    const float* foot_flat = rays.foot_flat.data();
    const std::size_t count = rays.px.size();
    double total_green = 0.0;
    // Green summed in float per 256 rays, flushed to double: float precision, double range.
    // Two passes per chunk: resolve every ray to a texel and a gain, then
    // write them out. The texel loads and stores of many rays are then in
    // flight together instead of each waiting behind its own resolve.
    static constexpr std::uint8_t kBlack[3] = {0, 0, 0};  // level rays: 0 * gain -> 0, adds 0 to the sum
    std::array<const std::uint8_t*, 256> texels;
    std::array<float, 256> texel_gains;
    for (std::size_t chunk = 0; chunk < count; chunk += 256) {
      const std::size_t chunk_end = std::min(count, chunk + 256);
      for (std::size_t i = chunk; i < chunk_end; ++i) {
        const Rays::Px& ray = ray_data[i];
        const auto b = static_cast<std::size_t>(ray.bin);
        const Bin& bin = bin_data[b];
        const float dx = fdx[b];
        const float dy = fdy[b];
        const float te = ray.tan_el;
        const float t_end = ray.t_end;
        const std::uint8_t* texel = nullptr;
        float gain = 1.0f;
        float hit_t = t_end;
        float nu = 0, nv = 0;  // detail coordinates (m)
        bool anomaly = false;
        for (int j = 0; j < bin.count; ++j) {
          const Hit& h = bin.hits[static_cast<std::size_t>(j)];
          if (h.t_in >= t_end) break;
          const Surface& p = surf[h.prim];
          const float z = cam + h.t_in * te;
          if (z >= p.z0 && z <= p.z1) {
            texel = sampleTexture(*p.tex, h.u_m, p.z1 - z, h.t_in * ray.foot);
            gain = h.shade * p.gain;
            hit_t = h.t_in;
            nu = h.u_m + p.noise_du;
            nv = z + p.noise_dv;
          } else if (te < 0.0f && z > p.z1 && p.z1 < cam) {  // the top, seen from above
            const float t = (p.z1 - cam) / te;
            if (t > h.t_out) continue;
            const float x = ox + t * dx, y = oy + t * dy;
            texel = sampleTexture(*p.tex, x, y, t * foot_flat[i]);
            gain = p.gain;
            hit_t = t;
            nu = x + p.noise_du;
            nv = y + p.noise_dv;
          } else if (te > 0.0f && z < p.z0 && p.z0 > cam) {  // the underside, seen from below
            const float t = (p.z0 - cam) / te;
            if (t > h.t_out) continue;
            const float x = ox + t * dx, y = oy + t * dy;
            texel = sampleTexture(*p.tex, x, y, t * foot_flat[i]);
            gain = 0.6f * p.gain;
            hit_t = t;
            nu = x + p.noise_du;
            nv = y + p.noise_dv;
          } else {
            continue;
          }
          anomaly = p.anomaly;
          break;
        }
        if (texel == nullptr) {
          if (!(t_end < kInf)) {
            texels[i - chunk] = kBlack;
            texel_gains[i - chunk] = 1.0f;
            if constexpr (kMask) mask_data[ray.pixel] = 0;
            continue;
          }
          const float x = ox + t_end * dx, y = oy + t_end * dy;
          const MipTexture& flat = te < 0.0f ? floor_tex : ceil_tex;
          texel = texelAt(flat.levels[static_cast<std::size_t>(ray.flat_lvl)], x, y);
          gain = te < 0.0f ? 0.9f : 1.0f;
          nu = x;
          nv = y;
        }
        const int du = static_cast<int>((nu + 1000.0f) * kNoiseTexelsPerM) & (kNoiseSide - 1);
        const int dv = static_cast<int>((nv + 1000.0f) * kNoiseTexelsPerM) & (kNoiseSide - 1);
        gain *= light * detail_data[dv * kNoiseSide + du];
        if (lamp_off) {
          const float x = ox + hit_t * dx, y = oy + hit_t * dy;
          const float ex = std::max({lamp_x0 - x, 0.0f, x - lamp_x1});
          const float ey = std::max({lamp_y0 - y, 0.0f, y - lamp_y1});
          const float f = std::min(std::hypot(ex, ey) / lamp_edge, 1.0f);
          gain *= lamp_gain + (1.0f - lamp_gain) * f;
        }
        texels[i - chunk] = texel;
        texel_gains[i - chunk] = gain;
        if constexpr (kMask) mask_data[ray.pixel] = anomaly ? 255 : 0;
      }
      float green_sum = 0.0f;
      for (std::size_t i = chunk; i < chunk_end; ++i) {
        const Rays::Px& ray = ray_data[i];
        const std::uint8_t* texel = texels[i - chunk];
        float gain = texel_gains[i - chunk];
        const float t0 = texel[0], t1 = texel[1], t2 = texel[2];
        green_sum += t1 * gain;
        if constexpr (kGains) gain *= ray.gain * extra_gain;
        gain = std::min(gain, 256.0f);
        std::uint8_t* o = out_data + 3 * ray.pixel;
        o[0] = satCapped(t0, gain);
        o[1] = satCapped(t1, gain);
        o[2] = satCapped(t2, gain);
      }
      total_green += green_sum;
    }
    return count == 0 ? 0.0 : total_green / static_cast<double>(count);
  }
};

WorldRenderer::WorldRenderer(const World& world, const dsp::CatadioptricModel& model, cv::Size raw_size,
                             Scenario scenario)
    : impl_(std::make_unique<Impl>()) {
  CV_Assert(dsp::validate(dsp::CameraModel(model), raw_size).hasValue());
  CV_Assert(world.floor_texture >= 0 && world.ceiling_texture >= 0);
  impl_->world = world;
  impl_->model = model;
  impl_->raw_size = raw_size;
  impl_->scenario = scenario;
  impl_->buildTextures();
  for (const Shape& s : world.shapes) impl_->statics.push_back(impl_->fromShape(s));
  impl_->seedSurfaces();
  impl_->buildRawRays();
}

WorldRenderer::~WorldRenderer() = default;
WorldRenderer::WorldRenderer(WorldRenderer&&) noexcept = default;
WorldRenderer& WorldRenderer::operator=(WorldRenderer&&) noexcept = default;

void WorldRenderer::setScenario(const Scenario& scenario) {
  const bool reseed = scenario.seed != impl_->scenario.seed ||
                      scenario.effects.noise_sigma != impl_->scenario.effects.noise_sigma;
  const bool revignette = scenario.effects.vignetting != impl_->scenario.effects.vignetting;
  impl_->scenario = scenario;
  if (reseed) impl_->seedSurfaces();
  if (revignette) impl_->buildRawRays();
  impl_->agc_gain = 1.0;
}

const Scenario& WorldRenderer::scenario() const { return impl_->scenario; }
double WorldRenderer::currentGain() const { return impl_->agc_gain; }

void WorldRenderer::renderRaw(const Pose2D& pose, double t_s, cv::Mat& raw_bgr) {
  Impl& m = *impl_;
  const CameraEffects& fx = m.scenario.effects;
  m.placeDynamics(t_s);
  m.castBins(m.raw_rays, pose);
  const float agc = static_cast<float>(fx.auto_gain ? m.agc_gain : 1.0);
  const double mean = m.shade(m.raw_rays, pose, m.raw_frame, nullptr, true, agc);
  if (fx.auto_gain && mean > 1.0) {
    // Steer towards the target in log space, as webcam AGC loops do (with a lag).
    const double wanted = std::clamp(fx.agc_target_mean / mean, 0.25, 4.0);
    m.agc_gain *= std::pow(wanted / m.agc_gain, fx.agc_rate);
  }
  if (!raw_bgr.isContinuous()) raw_bgr.release();  // a caller's ROI: the noise pass runs flat
  raw_bgr.create(m.raw_size, CV_8UC3);
  if (fx.blur_sigma_px > 0.0) {
    const int k = fx.blur_sigma_px < 0.8 ? 3 : 2 * static_cast<int>(std::ceil(2.5 * fx.blur_sigma_px)) + 1;
    cv::GaussianBlur(m.raw_frame, raw_bgr, {k, k}, fx.blur_sigma_px);
  } else {
    m.raw_frame.copyTo(raw_bgr);
  }
  if (fx.noise_sigma > 0.0) {
    const std::size_t n = static_cast<std::size_t>(m.raw_size.area()) * 3;
    const std::uint64_t h = mix(m.scenario.seed ^ mix(std::bit_cast<std::uint64_t>(t_s)));
    const std::int8_t* bank = m.noise.data() + h % (m.noise.size() - n);
    std::uint8_t* p = raw_bgr.data;  // continuous: created above
    for (std::size_t i = 0; i < n; ++i) p[i] = static_cast<std::uint8_t>(std::clamp(p[i] + bank[i], 0, 255));
  }
  if (fx.jpeg_quality > 0) {
    cv::imencode(".jpg", raw_bgr, m.jpeg, {cv::IMWRITE_JPEG_QUALITY, std::clamp(fx.jpeg_quality, 1, 100)});
    cv::imdecode(m.jpeg, cv::IMREAD_COLOR, &raw_bgr);
  }
}

void WorldRenderer::renderPanorama(const Pose2D& pose, double t_s, const dsp::PanoramaSpec& spec, cv::Mat& pano_bgr,
                                   cv::Mat* truth_mask) {
  CV_Assert(spec.valid());
  Impl& m = *impl_;
  m.preparePanorama(spec);
  m.placeDynamics(t_s);
  m.castBins(m.pano_rays, pose);
  pano_bgr.create(spec.height, spec.width, CV_8UC3);
  if (truth_mask != nullptr) truth_mask->create(spec.height, spec.width, CV_8UC1);
  m.shade(m.pano_rays, pose, pano_bgr, truth_mask, false, 1.0f);
}

void WorldRenderer::renderEquirect(const Pose2D& pose, double t_s, cv::Size size, cv::Mat& equirect_bgr) {
  CV_Assert(size.width >= 8 && size.height >= 2);
  Impl& m = *impl_;
  m.prepareEquirect(size);
  m.placeDynamics(t_s);
  m.castBins(m.equi_rays, pose);
  equirect_bgr.create(size, CV_8UC3);
  m.shade(m.equi_rays, pose, equirect_bgr, nullptr, false, 1.0f);
}

}  // namespace vigil::drivers::sim
