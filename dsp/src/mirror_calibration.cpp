// Mirror-ring calibration (docs/algorithms.md §1.2).
//
// Why not a Hough circle: in the real mirror images the wall beyond the mirror
// is bright, the ring holds strong inner structure (checkerboards, desk edges,
// the floor) and the rim runs past the top and bottom of the image, so the
// strongest circle of a Hough transform is often an inner one. Instead:
//   1. cast radial rays from a coarse centre (the image centre) and keep on
//      each ray the few strongest edges plus the outermost ones;
//   2. RANSAC a circle through edges of three well separated rays, scored by
//      the fraction of the rays that cross it inside the image and see an edge
//      on it — normalising by the rays that can see it lets a partly
//      cut-off rim beat a fully visible inner circle;
//   3. re-cast dense rays from the fitted centre, take the strongest edge in a
//      shrinking window around the fitted radius (sub-pixel), and fit the
//      circle geometrically with Tukey weights; repeat.
// The inner radius is the boundary of the dark central blob (the camera's
// reflection), found along rays from the rim centre as the first strong
// dark-to-bright step; its robust mode ignores the rays that run along the
// support rod.
#include "vigil/dsp/mirror_calibration.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

namespace vigil::dsp {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Circle {
  double cx = 0.0;
  double cy = 0.0;
  double r = 0.0;
};

struct EdgePoint {
  double x = 0.0;
  double y = 0.0;
  double radius = 0.0;    // along its ray, from the ray origin
  double strength = 0.0;  // |dI/dr|, grey levels per pixel
  int ray = 0;
};

// Bilinear sample of a CV_32F image; false outside the interior (a 2 px margin
// keeps the derivative stencil inside the image).
bool sampleBilinear(const cv::Mat& img, double x, double y, float& out) {
  constexpr double kMargin = 2.0;
  if (x < kMargin || y < kMargin || x > img.cols - 1 - kMargin || y > img.rows - 1 - kMargin) return false;
  const int x0 = static_cast<int>(x);
  const int y0 = static_cast<int>(y);
  const float fx = static_cast<float>(x - x0);
  const float fy = static_cast<float>(y - y0);
  const float* r0 = img.ptr<float>(y0);
  const float* r1 = img.ptr<float>(y0 + 1);
  const float top = r0[x0] + fx * (r0[x0 + 1] - r0[x0]);
  const float bottom = r1[x0] + fx * (r1[x0 + 1] - r1[x0]);
  out = top + fy * (bottom - top);
  return true;
}

// Samples I(r) at r = r_from + i (1 px steps) along the ray at `angle_rad`
// until the ray leaves the image or reaches r_to. Returns the sample count.
std::size_t radialProfile(const cv::Mat& grey, cv::Point2d origin, double angle_rad, double r_from,
                          double r_to, std::vector<float>& profile) {
  profile.clear();
  const double dx = std::cos(angle_rad);
  const double dy = std::sin(angle_rad);
  for (double r = r_from; r <= r_to; r += 1.0) {
    float v = 0.0F;
    if (!sampleBilinear(grey, origin.x + r * dx, origin.y + r * dy, v)) break;
    profile.push_back(v);
  }
  return profile.size();
}

// Central-difference derivative of a profile (grey levels per pixel); the
// two end samples get 0.
void derivative(const std::vector<float>& profile, std::vector<float>& d) {
  d.assign(profile.size(), 0.0F);
  for (std::size_t i = 1; i + 1 < profile.size(); ++i) d[i] = 0.5F * (profile[i + 1] - profile[i - 1]);
}

// Sub-pixel offset of a peak from a parabola through three samples.
double parabolicOffset(double left, double centre, double right) {
  const double denom = left - 2.0 * centre + right;
  if (std::abs(denom) < 1e-9) return 0.0;
  return std::clamp(0.5 * (left - right) / denom, -0.5, 0.5);
}

bool circleThrough(const EdgePoint& a, const EdgePoint& b, const EdgePoint& c, Circle& out) {
  const double bx = b.x - a.x;
  const double by = b.y - a.y;
  const double cx = c.x - a.x;
  const double cy = c.y - a.y;
  const double d = 2.0 * (bx * cy - by * cx);
  if (std::abs(d) < 1e-6) return false;
  const double b2 = bx * bx + by * by;
  const double c2 = cx * cx + cy * cy;
  const double ux = (cy * b2 - by * c2) / d;
  const double uy = (bx * c2 - cx * b2) / d;
  out = {a.x + ux, a.y + uy, std::hypot(ux, uy)};
  return true;
}

// Whether the ray from `origin` at `angle_rad` crosses `circle` at a point
// inside the image (so that the rim could have been seen on that ray). Returns
// that crossing's distance along the ray in `t`.
bool rayHitsCircleInImage(cv::Point2d origin, double angle_rad, const Circle& circle, cv::Size size,
                          double& t) {
  const double dx = std::cos(angle_rad);
  const double dy = std::sin(angle_rad);
  const double ox = origin.x - circle.cx;
  const double oy = origin.y - circle.cy;
  const double b = ox * dx + oy * dy;
  const double c = ox * ox + oy * oy - circle.r * circle.r;
  const double disc = b * b - c;
  if (disc < 0.0) return false;
  t = -b + std::sqrt(disc);  // the far crossing: the origin lies inside the ring
  if (t <= 0.0) return false;
  const double x = origin.x + t * dx;
  const double y = origin.y + t * dy;
  constexpr double kMargin = 4.0;
  return x >= kMargin && y >= kMargin && x <= size.width - 1 - kMargin && y <= size.height - 1 - kMargin;
}

// Geometric circle fit with Tukey bisquare re-weighting (Gauss-Newton).
// `weights_out` receives the final weights (0 for rejected points).
bool fitCircleRobust(const std::vector<EdgePoint>& pts, Circle& circle, std::vector<double>& weights_out,
                     double& rms_out) {
  if (pts.size() < 8) return false;
  std::vector<double> res(pts.size());
  std::vector<double> w(pts.size(), 1.0);
  for (int iter = 0; iter < 30; ++iter) {
    for (std::size_t i = 0; i < pts.size(); ++i)
      res[i] = std::hypot(pts[i].x - circle.cx, pts[i].y - circle.cy) - circle.r;
    // Robust scale from the median absolute residual; floored at half a pixel
    // so that a near-perfect fit does not reject JPEG-noise-level residuals.
    std::vector<double> absr(res.size());
    for (std::size_t i = 0; i < res.size(); ++i) absr[i] = std::abs(res[i]);
    auto mid = absr.begin() + static_cast<std::ptrdiff_t>(absr.size() / 2);
    std::nth_element(absr.begin(), mid, absr.end());
    const double sigma = std::max(0.5, 1.4826 * *mid);
    const double c = 4.685 * sigma;
    for (std::size_t i = 0; i < res.size(); ++i) {
      const double u = res[i] / c;
      w[i] = std::abs(u) < 1.0 ? (1.0 - u * u) * (1.0 - u * u) : 0.0;
    }
    Eigen::Matrix3d jtj = Eigen::Matrix3d::Zero();
    Eigen::Vector3d jtr = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (w[i] <= 0.0) continue;
      const double dxp = pts[i].x - circle.cx;
      const double dyp = pts[i].y - circle.cy;
      const double dist = std::max(1e-9, std::hypot(dxp, dyp));
      const Eigen::Vector3d j(-dxp / dist, -dyp / dist, -1.0);
      jtj += w[i] * j * j.transpose();
      jtr += w[i] * j * res[i];
    }
    if (std::abs(jtj.determinant()) < 1e-12) return false;
    const Eigen::Vector3d step = jtj.ldlt().solve(-jtr);
    circle.cx += step(0);
    circle.cy += step(1);
    circle.r += step(2);
    if (step.norm() < 1e-4) break;
  }
  double sum_w = 0.0;
  double sum_wr2 = 0.0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double r = std::hypot(pts[i].x - circle.cx, pts[i].y - circle.cy) - circle.r;
    res[i] = r;
    sum_w += w[i];
    sum_wr2 += w[i] * r * r;
  }
  weights_out = w;
  rms_out = sum_w > 0.0 ? std::sqrt(sum_wr2 / sum_w) : 0.0;
  return std::isfinite(circle.cx) && std::isfinite(circle.cy) && std::isfinite(circle.r) && circle.r > 0.0;
}

constexpr double kEdgeThreshold = 2.0;  // grey levels per pixel on the smoothed image

// Step 1: edge candidates along rays from a coarse origin. Per ray, the
// `strongest` strongest local maxima of |dI/dr| plus the `outermost` outermost
// ones (the rim is the outermost circular edge, but on some rays an object
// beyond the mirror, or a dim stretch of rim, would otherwise hide it).
std::vector<EdgePoint> coarseCandidates(const cv::Mat& grey, cv::Point2d origin, int rays, double r_from,
                                        std::size_t strongest, std::size_t outermost) {
  std::vector<EdgePoint> out;
  std::vector<float> profile;
  std::vector<float> d;
  const double r_to = std::hypot(grey.cols, grey.rows);
  for (int k = 0; k < rays; ++k) {
    const double a = 2.0 * kPi * k / rays;
    radialProfile(grey, origin, a, r_from, r_to, profile);
    derivative(profile, d);
    std::vector<EdgePoint> peaks;
    for (std::size_t i = 2; i + 2 < d.size(); ++i) {
      const float m = std::abs(d[i]);
      if (m < kEdgeThreshold || m < std::abs(d[i - 1]) || m < std::abs(d[i + 1])) continue;
      const double r = r_from + static_cast<double>(i);
      peaks.push_back({origin.x + r * std::cos(a), origin.y + r * std::sin(a), r, m, k});
    }
    std::vector<bool> keep(peaks.size(), false);
    for (std::size_t i = 0; i < std::min(outermost, peaks.size()); ++i) keep[peaks.size() - 1 - i] = true;
    std::vector<std::size_t> order(peaks.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](std::size_t x, std::size_t y) { return peaks[x].strength > peaks[y].strength; });
    for (std::size_t i = 0; i < std::min(strongest, order.size()); ++i) keep[order[i]] = true;
    for (std::size_t i = 0; i < peaks.size(); ++i)
      if (keep[i]) out.push_back(peaks[i]);
  }
  return out;
}

// Step 2: RANSAC over the candidates. Deterministic (fixed seed) so that the
// tool gives the same answer for the same image.
//
// A hypothesis is scored by the fraction of the rays that cross it inside the
// image which do see an edge on it: that lets a rim partly cut off by the
// image border compete with a fully visible inner circle. Of the well
// supported hypotheses the OUTERMOST wins — the rim is the outermost circular
// edge (docs/algorithms.md §1.2: inner structure is what a Hough transform
// wrongly locks onto); among hypotheses close to it, the best scored.
bool ransacRim(const std::vector<EdgePoint>& cands, cv::Point2d origin, int rays, cv::Size size,
               double min_radius, Circle& best) {
  if (cands.size() < 3) return false;
  std::vector<std::vector<std::size_t>> by_ray(static_cast<std::size_t>(rays));
  for (std::size_t i = 0; i < cands.size(); ++i) by_ray[static_cast<std::size_t>(cands[i].ray)].push_back(i);
  struct Hypothesis {
    Circle c;
    double frac = 0.0;
    int support = 0;
  };
  std::vector<Hypothesis> hyps;
  cv::RNG rng(0x5eed);
  constexpr double kTol = 3.0;
  const int min_sep = rays / 12;  // the three rays at least 30 deg apart
  const int n = static_cast<int>(cands.size());
  auto sep = [&](int i, int j) {
    const int dd = std::abs(i - j) % rays;
    return std::min(dd, rays - dd);
  };
  for (int it = 0; it < 4000; ++it) {
    const auto& a = cands[static_cast<std::size_t>(rng.uniform(0, n))];
    const auto& b = cands[static_cast<std::size_t>(rng.uniform(0, n))];
    const auto& c = cands[static_cast<std::size_t>(rng.uniform(0, n))];
    if (sep(a.ray, b.ray) < min_sep || sep(a.ray, c.ray) < min_sep || sep(b.ray, c.ray) < min_sep) continue;
    Circle h;
    if (!circleThrough(a, b, c, h)) continue;
    if (h.r < min_radius || h.cx < 0 || h.cy < 0 || h.cx >= size.width || h.cy >= size.height) continue;
    if (std::hypot(h.cx - origin.x, h.cy - origin.y) > 0.5 * h.r) continue;
    int visible = 0;
    int support = 0;
    for (int k = 0; k < rays; ++k) {
      double t = 0.0;
      if (!rayHitsCircleInImage(origin, 2.0 * kPi * k / rays, h, size, t)) continue;
      ++visible;
      for (std::size_t idx : by_ray[static_cast<std::size_t>(k)]) {
        const auto& p = cands[idx];
        if (std::abs(std::hypot(p.x - h.cx, p.y - h.cy) - h.r) < kTol) {
          ++support;
          break;
        }
      }
    }
    if (visible < rays / 6) continue;  // too little of it inside the image to judge
    hyps.push_back({h, static_cast<double>(support) / visible, support});
  }
  if (hyps.empty()) return false;
  auto score = [](const Hypothesis& h) { return h.frac * std::sqrt(static_cast<double>(h.support)); };
  // "Well supported": most of its visible length is edge, and a fair number of
  // rays (a short lucky arc of clutter must not qualify).
  const int min_support = rays / 8;
  const Hypothesis* outer = nullptr;
  for (const auto& h : hyps)
    if (h.frac >= 0.5 && h.support >= min_support && (outer == nullptr || h.c.r > outer->c.r)) outer = &h;
  const Hypothesis* pick = nullptr;
  if (outer != nullptr) {
    for (const auto& h : hyps) {
      const bool near = std::hypot(h.c.cx - outer->c.cx, h.c.cy - outer->c.cy) < 10.0 &&
                        std::abs(h.c.r - outer->c.r) < 10.0;
      if (near && h.frac >= 0.5 && h.support >= min_support && (pick == nullptr || score(h) > score(*pick)))
        pick = &h;
    }
  } else {
    for (const auto& h : hyps)
      if (pick == nullptr || score(h) > score(*pick)) pick = &h;
  }
  best = pick->c;
  return true;
}

// Step 3: dense rays from the current centre, strongest edge within
// +-window of the current radius, sub-pixel.
std::vector<EdgePoint> rimPoints(const cv::Mat& grey, const Circle& c, int rays, double window) {
  std::vector<EdgePoint> out;
  std::vector<float> profile;
  std::vector<float> d;
  const cv::Point2d origin(c.cx, c.cy);
  const double r_from = std::max(1.0, c.r - window - 2.0);
  for (int k = 0; k < rays; ++k) {
    const double a = 2.0 * kPi * k / rays;
    radialProfile(grey, origin, a, r_from, c.r + window + 2.0, profile);
    derivative(profile, d);
    std::size_t best_i = 0;
    float best_m = 0.0F;
    for (std::size_t i = 1; i + 1 < d.size(); ++i) {
      const double r = r_from + static_cast<double>(i);
      if (std::abs(r - c.r) > window) continue;
      const float m = std::abs(d[i]);
      if (m > best_m) {
        best_m = m;
        best_i = i;
      }
    }
    if (best_m < kEdgeThreshold || best_i < 2 || best_i + 2 >= d.size()) continue;
    const double off = parabolicOffset(std::abs(d[best_i - 1]), best_m, std::abs(d[best_i + 1]));
    const double r = r_from + static_cast<double>(best_i) + off;
    out.push_back({origin.x + r * std::cos(a), origin.y + r * std::sin(a), r, best_m, k});
  }
  return out;
}

// Inner radius: along each ray from the centre, the first strong
// dark-to-bright step (the edge of the camera's reflection); the mode of those
// radii (rays along the rod or through dark scene parts give larger values).
bool innerRadius(const cv::Mat& grey, const Circle& rim, double& r_inner) {
  constexpr int kRays = 360;
  const cv::Point2d origin(rim.cx, rim.cy);
  const double r_max = 0.5 * rim.r;
  std::vector<float> profile;
  std::vector<float> d;
  std::vector<double> radii;
  for (int k = 0; k < kRays; ++k) {
    const double a = 2.0 * kPi * k / kRays;
    const std::size_t n = radialProfile(grey, origin, a, 0.0, r_max, profile);
    if (n < 8) continue;
    derivative(profile, d);
    float dmax = 0.0F;
    for (float v : d) dmax = std::max(dmax, v);
    if (dmax < 2.0F * kEdgeThreshold) continue;
    for (std::size_t i = 3; i + 2 < d.size(); ++i) {
      if (d[i] >= 0.5F * dmax && d[i] >= d[i - 1] && d[i] >= d[i + 1]) {
        radii.push_back(static_cast<double>(i) + parabolicOffset(d[i - 1], d[i], d[i + 1]));
        break;
      }
    }
  }
  if (radii.size() < kRays / 4) return false;
  // Mode by a 2 px-bandwidth vote, then the median of the radii near it.
  std::sort(radii.begin(), radii.end());
  std::size_t best_lo = 0;
  std::size_t best_count = 0;
  for (std::size_t lo = 0, hi = 0; lo < radii.size(); ++lo) {
    while (hi < radii.size() && radii[hi] - radii[lo] <= 4.0) ++hi;
    if (hi - lo > best_count) {
      best_count = hi - lo;
      best_lo = lo;
    }
  }
  if (best_count < radii.size() / 5) return false;
  const double centre = radii[best_lo + best_count / 2];
  std::vector<double> near;
  for (double r : radii)
    if (std::abs(r - centre) <= 4.0) near.push_back(r);
  std::nth_element(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(near.size() / 2), near.end());
  r_inner = near[near.size() / 2];
  return true;
}

}  // namespace

Expected<MirrorCalibration> calibrateMirror(const cv::Mat& image) {
  if (image.empty()) return makeError("calibrateMirror: empty image");
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3 && image.channels() != 4))
    return makeError("calibrateMirror: expected an 8-bit grey, BGR or BGRA image");
  if (image.cols < 64 || image.rows < 64) return makeError("calibrateMirror: image smaller than 64x64");

  cv::Mat grey8;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey8, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, grey8, cv::COLOR_BGRA2GRAY);
  } else {
    grey8 = image;
  }
  cv::Mat grey;
  grey8.convertTo(grey, CV_32F);
  // Smoothing makes |dI/dr| peak on the rim rather than on JPEG blocking and
  // sensor noise; sigma 1.5 px keeps the rim (a few px wide) sharp.
  cv::GaussianBlur(grey, grey, cv::Size(0, 0), 1.5);

  const cv::Size size = image.size();
  const int min_dim = std::min(size.width, size.height);
  const cv::Point2d coarse(0.5 * (size.width - 1), 0.5 * (size.height - 1));

  constexpr int kCoarseRays = 360;
  const auto cands = coarseCandidates(grey, coarse, kCoarseRays, 0.15 * min_dim, 4, 3);
  Circle rim;
  if (!ransacRim(cands, coarse, kCoarseRays, size, 0.25 * min_dim, rim))
    return makeError("calibrateMirror: no circular mirror rim found");

  // Refinement: windows shrink as the centre settles.
  constexpr int kFineRays = 720;
  double rms = 0.0;
  double support = 0.0;
  const std::array<double, 5> windows{12.0, 8.0, 5.0, 4.0, 4.0};
  for (double window : windows) {
    const auto pts = rimPoints(grey, rim, kFineRays, window);
    std::vector<double> w;
    Circle next = rim;
    if (!fitCircleRobust(pts, next, w, rms)) return makeError("calibrateMirror: rim fit did not converge");
    rim = next;
    int visible = 0;
    for (int k = 0; k < kFineRays; ++k) {
      double t = 0.0;
      if (rayHitsCircleInImage({rim.cx, rim.cy}, 2.0 * kPi * k / kFineRays, rim, size, t)) ++visible;
    }
    int inliers = 0;
    for (double wi : w)
      if (wi > 0.0) ++inliers;
    support = visible > 0 ? static_cast<double>(inliers) / visible : 0.0;
  }
  if (support < 0.3)
    return makeError("calibrateMirror: rim too weak (only " +
                     std::to_string(static_cast<int>(support * 100.0)) + "% of rays agree on one circle)");

  double r_inner = 0.0;
  if (!innerRadius(grey, rim, r_inner))
    return makeError("calibrateMirror: no dark central blob inside the rim");

  MirrorCalibration out;
  out.cx_px = rim.cx;
  out.cy_px = rim.cy;
  out.r_outer_px = rim.r;
  out.r_inner_px = r_inner;
  out.rim_support = std::min(1.0, support);
  out.rim_rms_px = rms;
  return out;
}

}  // namespace vigil::dsp
