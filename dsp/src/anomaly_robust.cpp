#include "vigil/dsp/anomaly_robust.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <string>
#include <utility>

#include <opencv2/imgproc.hpp>

namespace vigil::dsp {

namespace {

// Channel c of row y of an image split into planes (splitPlanes): rows
// c * height + y of a single-channel Mat.
const std::uint8_t* planeRow(const cv::Mat& planes, int height, int c, int y) {
  return planes.ptr<std::uint8_t>(c * height + y);
}

// The colour image as three 8-bit planes (rows c * height + y), or the grey
// image as it is. Every per-pixel colour loop below then reads unit-stride
// rows and vectorises; the interleaved 3-byte pixels (stride-3 byte loads)
// do not on SSE2 (-fopt-info-vec: "relevant stmt not supported").
// cv::split deinterleaves with OpenCV's SIMD (a scalar loop was 1M
// instructions an image) and, into views of the right size, allocates
// nothing.
void splitPlanes(const cv::Mat& image, cv::Mat& planes) {
  if (image.channels() == 1) {
    image.copyTo(planes);
    return;
  }
  planes.create(3 * image.rows, image.cols, CV_8UC1);
  cv::Mat views[3] = {planes.rowRange(0, image.rows), planes.rowRange(image.rows, 2 * image.rows),
                      planes.rowRange(2 * image.rows, 3 * image.rows)};
  cv::split(image, views);
}

// BT.601 luma in 8-bit fixed point from the planes; a hand loop because
// cv::cvtColor's parallel_for_ allocates its context on every call.
void toGrey(const cv::Mat& planes, int channels, cv::Mat& grey) {
  const int h = planes.rows / channels;
  grey.create(h, planes.cols, CV_8UC1);
  if (channels == 1) {
    planes.copyTo(grey);
    return;
  }
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* b = planeRow(planes, h, 0, y);
    const std::uint8_t* g = planeRow(planes, h, 1, y);
    const std::uint8_t* r = planeRow(planes, h, 2, y);
    auto* out = grey.ptr<std::uint8_t>(y);
    const int w = planes.cols;  // a local bound: the byte stores could alias the Mat's fields
    for (int x = 0; x < w; ++x)
      out[x] = static_cast<std::uint8_t>((29 * b[x] + 150 * g[x] + 77 * r[x] + 128) >> 8);
  }
}

// out = image with its last p columns before it and its first p after it:
// the panorama's azimuth continued across the seam both ways.
void wrapColumns(const cv::Mat& image, int p, cv::Mat& out) {
  out.create(image.rows, image.cols + 2 * p, image.type());
  const std::size_t pixel = image.elemSize();
  const auto side = static_cast<std::size_t>(p) * pixel;
  const auto row = static_cast<std::size_t>(image.cols) * pixel;
  for (int y = 0; y < image.rows; ++y) {
    const auto* in = image.ptr<std::uint8_t>(y);
    auto* o = out.ptr<std::uint8_t>(y);
    std::copy_n(in + row - side, side, o);
    std::copy_n(in, row, o + side);
    std::copy_n(in, side, o + side + row);
  }
}

// c ? a : b on the bits: a select the vectoriser takes. A ternary on floats
// becomes a branch around a trapping operation (the product, the quotient)
// that GCC will not if-convert under -ftrapping-math ("control flow in
// loop").
inline float pick(bool c, float a, float b) {
  const std::uint32_t m = 0U - static_cast<std::uint32_t>(c);
  return std::bit_cast<float>((std::bit_cast<std::uint32_t>(a) & m) | (std::bit_cast<std::uint32_t>(b) & ~m));
}

// Chromaticity (B, G, R) / (B + G + R) per pixel of a colour image, as three
// float planes (rows c * height + y), or kNoChroma where B + G + R < min_sum
// (the chromaticity of dark pixels is noise): the neighbourhood chroma
// test's lookup. 1 / sum is the same float quotient the former per-level
// table held; computed, it vectorises.
constexpr float kNoChroma = 100.0f;  // any L1 distance to it exceeds the largest real one, 2
// The row kernels below take __restrict pointers: without them GCC cannot
// tell the float stores from the byte loads (bytes alias anything) and
// leaves the loops scalar ("no vectype for stmt").
void chromaRow(const std::uint8_t* __restrict p0, const std::uint8_t* __restrict p1,
               const std::uint8_t* __restrict p2, int min_sum, int w, float* __restrict o0,
               float* __restrict o1, float* __restrict o2) {
  for (int x = 0; x < w; ++x) {
    const int sum = p0[x] + p1[x] + p2[x];
    const bool dark = (sum < min_sum) | (sum == 0);
    const float inv = 1.0f / static_cast<float>(sum + (sum == 0 ? 1 : 0));  // sum 0 is dark: any value
    o0[x] = pick(dark, kNoChroma, static_cast<float>(p0[x]) * inv);
    o1[x] = pick(dark, kNoChroma, static_cast<float>(p1[x]) * inv);
    o2[x] = pick(dark, kNoChroma, static_cast<float>(p2[x]) * inv);
  }
}
void toChroma(const cv::Mat& planes, int min_sum, cv::Mat& chroma) {
  const int h = planes.rows / 3;
  chroma.create(planes.rows, planes.cols, CV_32FC1);
  for (int y = 0; y < h; ++y)
    chromaRow(planeRow(planes, h, 0, y), planeRow(planes, h, 1, y), planeRow(planes, h, 2, y), min_sum,
              planes.cols, chroma.ptr<float>(y), chroma.ptr<float>(h + y), chroma.ptr<float>(2 * h + y));
}

// The live column x - d brought into 0..w-1 across the panorama's seam (the
// DP ran on images extended in azimuth, so a partner may lie beyond either
// border); without the wrap it is in range already.
inline int wrapColumn(int x, int w) {
  x += w & -static_cast<int>(x < 0);  // selects, branch-free
  return x - (w & -static_cast<int>(x >= w));
}

// The live pixel of each reference pixel: x - d, or x itself where the DP
// left the reference pixel unmatched (a safe index, whose scores are
// computed and dropped).
void partnerRow(const std::uint8_t* __restrict occ, const std::int16_t* __restrict d, int w,
                std::int32_t* __restrict partner) {
  for (int x = 0; x < w; ++x) partner[x] = wrapColumn(x - (d[x] & -static_cast<int>(occ[x] == 0)), w);
}

// dst[x] = src[partner[x]]: the live side in reference order.
void gatherRow(const float* __restrict src, const std::int32_t* __restrict partner, int w,
               float* __restrict dst) {
  for (int x = 0; x < w; ++x) dst[x] = src[partner[x]];
}
void gatherRow(const std::uint32_t* __restrict src, const std::int32_t* __restrict partner, int w,
               std::uint32_t* __restrict dst) {
  for (int x = 0; x < w; ++x) dst[x] = src[partner[x]];
}

// Channel c of a packed pixel (packLive).
inline float channel(std::uint32_t v, int c) {
  return static_cast<float>((v >> (8 * c)) & 0xFFU);
}

// A row of the live image packed one pixel a word (B | G << 8 | R << 16, or
// the grey level): the colour terms then gather one word per pixel instead
// of three bytes and three chromaticities.
void packRow(const std::uint8_t* __restrict p0, const std::uint8_t* __restrict p1,
             const std::uint8_t* __restrict p2, int w, std::uint32_t* __restrict out) {
  for (int x = 0; x < w; ++x)
    out[x] = static_cast<std::uint32_t>(p0[x]) | static_cast<std::uint32_t>(p1[x]) << 8 |
             static_cast<std::uint32_t>(p2[x]) << 16;
}
void packRow(const std::uint8_t* __restrict p0, int w, std::uint32_t* __restrict out) {
  for (int x = 0; x < w; ++x) out[x] = p0[x];
}

void structureRow(const float* __restrict zr, const float* __restrict zl, float inv_structure, int w,
                  float* __restrict s) {
  for (int x = 0; x < w; ++x) s[x] = std::abs(zr[x] - zl[x]) * inv_structure;
}

// The live pixel's chromaticity (from its packed bytes, as toChroma makes
// it: the same quotient and product) against the nearest of the
// reference's at its partner (m) and just above (u) and below (d). A dark
// live pixel has none (toChroma's kNoChroma) and adds nothing.
void chromaSearchRow(const float* __restrict u0, const float* __restrict u1, const float* __restrict u2,
                     const float* __restrict m0, const float* __restrict m1, const float* __restrict m2,
                     const float* __restrict d0, const float* __restrict d1, const float* __restrict d2,
                     const std::uint32_t* __restrict live, int min_sum, float inv_chroma, int w,
                     float* __restrict s) {
  for (int x = 0; x < w; ++x) {
    const std::uint32_t v = live[x];
    const int l0 = static_cast<int>(v & 0xFFU);
    const int l1 = static_cast<int>((v >> 8) & 0xFFU);
    const int l2 = static_cast<int>((v >> 16) & 0xFFU);
    const int sum = l0 + l1 + l2;
    const bool dark = (sum < min_sum) | (sum == 0);
    const float inv = 1.0f / static_cast<float>(sum + (sum == 0 ? 1 : 0));
    const float b0 = static_cast<float>(l0) * inv;
    const float b1 = static_cast<float>(l1) * inv;
    const float b2 = static_cast<float>(l2) * inv;
    float best = kNoChroma;
    best = std::min(best, std::abs(u0[x] - b0) + std::abs(u1[x] - b1) + std::abs(u2[x] - b2));
    best = std::min(best, std::abs(m0[x] - b0) + std::abs(m1[x] - b1) + std::abs(m2[x] - b2));
    best = std::min(best, std::abs(d0[x] - b0) + std::abs(d1[x] - b1) + std::abs(d2[x] - b2));
    s[x] = pick(!dark & (best <= 2.0f), s[x] + best * inv_chroma, s[x]);
  }
}

// The partner's chromaticity alone, from the bytes (a: reference planes,
// live: packed).
void chromaPartnerRow(const std::uint8_t* __restrict a0, const std::uint8_t* __restrict a1,
                      const std::uint8_t* __restrict a2, const std::uint32_t* __restrict live, int min_sum,
                      float inv_chroma, int w, float* __restrict s) {
  for (int x = 0; x < w; ++x) {
    const float b0 = channel(live[x], 0);
    const float b1 = channel(live[x], 1);
    const float b2 = channel(live[x], 2);
    const int sum_a = a0[x] + a1[x] + a2[x];
    const int sum_b = static_cast<int>(b0 + b1 + b2);  // small integers: exact
    // Chromaticities c / sum: a global or smooth gain cancels.
    const float ia = 1.0f / static_cast<float>(sum_a);
    const float ib = 1.0f / static_cast<float>(sum_b);
    float chroma = 0.0f;
    chroma += std::abs(static_cast<float>(a0[x]) * ia - b0 * ib);
    chroma += std::abs(static_cast<float>(a1[x]) * ia - b1 * ib);
    chroma += std::abs(static_cast<float>(a2[x]) * ia - b2 * ib);
    s[x] = pick((sum_a >= min_sum) & (sum_b >= min_sum), s[x] + chroma * inv_chroma, s[x]);
  }
}

// s += (a - b) / (a + b) / threshold where the live contrast b is below
// the reference's a (both at least the floor, so the sum is positive):
// texture lost only. Texture gained is left to the structure term: where a
// lamp's pool ends, the soft edge of the light is a ramp within the window
// that raises sigma / mu over a flat wall (measured: both ways flagged
// 97-100 % of the lamp-off frames).
void textureRow(const float* __restrict a, const float* __restrict b, float inv_texture, int w,
                float* __restrict s) {
  for (int x = 0; x < w; ++x) s[x] += std::max(a[x] - b[x], 0.0f) / (a[x] + b[x]) * inv_texture;
}

void brightnessRow(const float* __restrict lr, const float* __restrict gn, float inv_brightness, int w,
                   float* __restrict s) {
  for (int x = 0; x < w; ++x) s[x] += std::abs(lr[x] - gn[x]) * inv_brightness;
}

// The Manhattan RGB distance of reference (a) and live (packed) with the
// live pixel times k = e^-G, / the threshold.
void colourRow(const std::uint8_t* __restrict a0, const std::uint8_t* __restrict a1,
               const std::uint8_t* __restrict a2, const std::uint32_t* __restrict live,
               const float* __restrict k, float inv_colour, int w, float* __restrict dst) {
  for (int x = 0; x < w; ++x) {
    float dist = 0.0f;
    dist += std::abs(static_cast<float>(a0[x]) - k[x] * channel(live[x], 0));
    dist += std::abs(static_cast<float>(a1[x]) - k[x] * channel(live[x], 1));
    dist += std::abs(static_cast<float>(a2[x]) - k[x] * channel(live[x], 2));
    dst[x] = dist * inv_colour;
  }
}
void colourRow(const std::uint8_t* __restrict a0, const std::uint32_t* __restrict live,
               const float* __restrict k, float inv_colour, int w, float* __restrict dst) {
  for (int x = 0; x < w; ++x) {
    float dist = 0.0f;
    dist += std::abs(static_cast<float>(a0[x]) - k[x] * channel(live[x], 0));
    dist *= 3.0f;  // grey counts its one channel three times
    dst[x] = dist * inv_colour;
  }
}

// ln(v + 8) for every grey level: the brightness term's log ratio. The
// offset keeps the ratio of near-black pixels (noise) from exploding.
const std::array<float, 256> kLogOffset = [] {
  std::array<float, 256> t{};
  for (std::size_t v = 0; v < t.size(); ++v) t[v] = std::log(static_cast<float>(v) + 8.0f);
  return t;
}();

}  // namespace

// Per matched pair (reference x, live x - d): the change score of the live
// pixel, 0 where the live pixel has no partner (occlusions are ignored, as
// in §4.2). In three steps per row so that the arithmetic vectorises: the
// live side gathered into reference order (dst[x] = src[x - d[x]]), the
// scores computed over whole rows, one pass per term, then scattered back to
// the live pixels. Each score is the same float expression, evaluated in the
// same order, as when it was one scalar loop (the masks are bit-identical).
template <int C>
void RobustStereoDetector::scorePairs(const Prepared& live_image, const Prepared& reference, int row0,
                                      int row1, bool score_only) {
  const cv::Mat& reference_planes = reference.planes;
  const RobustAnomalyParams& params = params_;
  const float inv_structure = static_cast<float>(1.0 / params.structure_threshold);
  const bool use_chroma = C == 3 && params.chroma_threshold > 0.0;
  const float inv_chroma = use_chroma ? static_cast<float>(1.0 / params.chroma_threshold) : 0.0f;
  const int min_sum = params.chroma_min_sum;
  const bool chroma_search = use_chroma && params.chroma_neighbourhood;
  const int h = reference.z.rows;
  const int w = reference.z.cols;
  const bool use_texture = params.texture_threshold > 0.0;
  const float inv_texture = use_texture ? static_cast<float>(1.0 / params.texture_threshold) : 0.0f;
  const bool use_brightness = params.brightness_threshold > 0.0;
  const float inv_brightness = use_brightness ? static_cast<float>(1.0 / params.brightness_threshold) : 0.0f;
  // The score alone (the references' disagreement): the colour test only
  // grows blobs, so it is left out there, and so is the evidence.
  const bool use_colour = params.colour_threshold > 0.0 && !(score_only && params.seed_threshold > 0.0);
  const float inv_colour = use_colour ? static_cast<float>(1.0 / params.colour_threshold) : 0.0f;
  // With hysteresis the colour test only grows blobs (pair_colour); the
  // seeds stay structure and chromaticity, which a lamp's pool keeps.
  const bool colour_grows = use_colour && params.seed_threshold > 0.0;
  // The live bytes are gathered for the colour and chromaticity terms; the
  // evidence needs its own copy of the score when a later term changes it.
  const bool live_bytes = use_colour || use_chroma;
  const bool separate_evidence = use_brightness || (use_colour && !colour_grows);
  const auto wz = static_cast<std::size_t>(w);
  float* slot[kPairSlots];
  for (int i = 0; i < kPairSlots; ++i) slot[i] = pair_rows_.data() + static_cast<std::size_t>(i) * wz;
  float* const s = slot[kSlotScore];
  float* const ev_score = separate_evidence ? slot[kSlotEvidence] : s;
  float* const colour = slot[kSlotColour];
  std::int32_t* const partner = partner_.data();
  std::uint32_t* const live = live_row_.data();
  for (int y = row0; y < row1; ++y) {
    const auto* zr = reference.z.ptr<float>(y);
    const auto* d = disparity_.ptr<std::int16_t>(y);
    const auto* occ = occluded_.ptr<std::uint8_t>(y);
    // 1. The live side in reference order.
    partnerRow(occ, d, w, partner);
    gatherRow(live_image.z.ptr<float>(y), partner, w, slot[kSlotZ]);
    if (live_bytes) gatherRow(live_image.packed.ptr<std::uint32_t>(y), partner, w, live);
    if (use_colour) gatherRow(gain_k_.ptr<float>(y), partner, w, slot[kSlotGainK]);
    if (use_texture) gatherRow(live_image.contrast.ptr<float>(y), partner, w, slot[kSlotContrast]);
    if (use_brightness) {
      gatherRow(log_ratio_.ptr<float>(y), partner, w, slot[kSlotLogRatio]);
      gatherRow(gain_.ptr<float>(y), partner, w, slot[kSlotGain]);
    }

    // 2. The terms, whole rows at a time.
    structureRow(zr, slot[kSlotZ], inv_structure, w, s);
    if (chroma_search) {
      // The live pixel's chromaticity against the nearest of its partner's
      // and the two above and below: the DP aligns the rows only, and the
      // floor near the robot moves vertically too when the robot is off the
      // taught path; a patterned carpet then changes colour pixel by pixel
      // while an object's colour is near none of the reference's. (The
      // 3 x 3 neighbourhood was slower and found less: lab total 0.62
      // against 0.56.) At the first and last row a neighbour row repeats
      // the partner's: the minimum is the same.
      auto ref = [&](int c, int row) { return reference.chroma.ptr<float>(c * h + row); };
      const int up = std::max(0, y - 1);
      const int down = std::min(h - 1, y + 1);
      chromaSearchRow(ref(0, up), ref(1, up), ref(2, up), ref(0, y), ref(1, y), ref(2, y), ref(0, down),
                      ref(1, down), ref(2, down), live, min_sum, inv_chroma, w, s);
    } else if (use_chroma) {
      chromaPartnerRow(planeRow(reference_planes, h, 0, y), planeRow(reference_planes, h, 1, y),
                       planeRow(reference_planes, h, 2, y), live, min_sum, inv_chroma, w, s);
    }
    if (use_texture) textureRow(reference.contrast.ptr<float>(y), slot[kSlotContrast], inv_texture, w, s);
    // Evidence: structure or colour changed by themselves. A lamp's pool
    // dims a wall and keeps its texture and colour; an object replaces
    // them, at least along its outline (filterBlobs() keeps a blob only with
    // enough evidence in it).
    if (separate_evidence) std::copy_n(s, w, ev_score);
    if (use_brightness) brightnessRow(slot[kSlotLogRatio], slot[kSlotGain], inv_brightness, w, s);
    if (use_colour) {
      // The dense method's Manhattan RGB test (§4.2) after taking the
      // lighting out: live / g ~ reference where only the light changed.
      // k = e^-G, interpolated between the cells' (no exp per pixel).
      // Without hysteresis the colour test alone decides the change;
      // structure and chromaticity are then only the evidence filterBlobs() asks
      // of a blob (measured: their partial scores added to it doubled the
      // false positives in the lab).
      float* dst = colour_grows ? colour : s;
      if constexpr (C == 3)
        colourRow(planeRow(reference_planes, h, 0, y), planeRow(reference_planes, h, 1, y),
                  planeRow(reference_planes, h, 2, y), live, slot[kSlotGainK], inv_colour, w, dst);
      else
        colourRow(planeRow(reference_planes, h, 0, y), live, slot[kSlotGainK], inv_colour, w, dst);
    }

    // 3. Back to the live pixels; those without a partner score 0.
    auto* out = pair_score_.ptr<float>(y);
    std::fill(out, out + w, 0.0f);  // not Mat::setTo: it allocates a scalar buffer per call
    if (score_only) {
      for (int x = 0; x < w; ++x)
        if (occ[x] == 0) out[partner[x]] = s[x];
      continue;
    }
    auto* col = colour_grows ? pair_colour_.ptr<float>(y) : nullptr;
    auto* ev = evidence_.ptr<std::uint8_t>(y);
    std::fill(ev, ev + w, std::uint8_t{0});
    if (col != nullptr) std::fill(col, col + w, 0.0f);
    for (int x = 0; x < w; ++x) {
      if (occ[x] != 0) continue;
      const int xl = partner[x];
      ev[xl] = ev_score[x] > 1.0f ? 255 : 0;
      out[xl] = s[x];
      if (col != nullptr) col[xl] = colour[x];
    }
  }
}

namespace {

// out_g[x] = the running sum of cs_g over the window [x - half, x + half]
// cut at the border, for kRows rows side by side: each row's sum is one
// serial chain of float additions, in the order the one-row loop made them
// (so the sums are the same bits), and kRows independent chains keep the
// adder busy where one chain waits out each addition's latency (the box
// means were latency-bound: 6.5 % of the bracketed call for 4 % of its
// instructions).
template <std::size_t kRows>
void runningSums(const float* const* cs, int w, int half, float* const* out) {
  std::array<float, kRows> run{};
  for (int x = 0; x < std::min(half, w); ++x)
    for (std::size_t g = 0; g < kRows; ++g) run[g] += cs[g][x];
  for (int x = 0; x < w; ++x) {
    if (x + half < w)
      for (std::size_t g = 0; g < kRows; ++g) run[g] += cs[g][x + half];
    if (x - half - 1 >= 0)
      for (std::size_t g = 0; g < kRows; ++g) run[g] -= cs[g][x - half - 1];
    for (std::size_t g = 0; g < kRows; ++g) out[g][x] = run[g];
  }
}

// out[x] /= the pixels of the window at x: rows_in rows times cols[x]
// columns, apart from the chains so that the divisions vectorise. Small
// integers: their float product is the integer product exactly.
void divideByWindow(float rows_in, const float* __restrict cols, int w, float* __restrict out) {
  for (int x = 0; x < w; ++x) out[x] = out[x] / (rows_in * cols[x]);
}

// dst = the mean of src (CV_32FC1) over a window x window box cut at the
// image border (divided by the pixels inside). Running sums, down each
// column then along each row; allocation-free once column_sum has held the
// rows (cv::blur builds a filter engine per call).
void boxMean(const cv::Mat& src, int window, std::vector<float>& column_sum, cv::Mat& dst) {
  constexpr int kRows = 8;  // rows whose sums along x run side by side
  const int w = src.cols;
  const int h = src.rows;
  const int half = window / 2;
  const auto wz = static_cast<std::size_t>(w);
  dst.create(src.size(), CV_32FC1);
  // The running column sums, then their state at each row of a group, then
  // the columns in each column's window.
  column_sum.assign((kRows + 2) * wz, 0.0f);  // capacity kept: no allocation after the first
  float* cs = column_sum.data();
  float* cols = cs + static_cast<std::size_t>(kRows + 1) * wz;
  for (int x = 0; x < w; ++x)
    cols[x] = static_cast<float>(std::min(w - 1, x + half) - std::max(0, x - half) + 1);
  int rows_in = 0;
  for (int r = 0; r < std::min(half, h); ++r, ++rows_in) {
    const auto* s = src.ptr<float>(r);
    for (int x = 0; x < w; ++x) cs[x] += s[x];
  }
  const float* group_cs[kRows];
  float* group_out[kRows];
  int group_rows_in[kRows];
  for (int y0 = 0; y0 < h; y0 += kRows) {
    const int rows = std::min(kRows, h - y0);
    for (int g = 0; g < rows; ++g) {
      const int y = y0 + g;
      if (y + half < h) {
        const auto* s = src.ptr<float>(y + half);
        for (int x = 0; x < w; ++x) cs[x] += s[x];
        ++rows_in;
      }
      if (y - half - 1 >= 0) {
        const auto* s = src.ptr<float>(y - half - 1);
        for (int x = 0; x < w; ++x) cs[x] -= s[x];
        --rows_in;
      }
      float* copy = cs + static_cast<std::size_t>(g + 1) * wz;
      std::copy_n(cs, w, copy);
      group_cs[g] = copy;
      group_out[g] = dst.ptr<float>(y);
      group_rows_in[g] = rows_in;
    }
    if (rows == kRows)
      runningSums<static_cast<std::size_t>(kRows)>(group_cs, w, half, group_out);
    else
      for (int g = 0; g < rows; ++g) runningSums<1>(group_cs + g, w, half, group_out + g);
    for (int g = 0; g < rows; ++g)
      divideByWindow(static_cast<float>(group_rows_in[g]), cols, w, group_out[g]);
  }
}

// out[x] = the minimum (erode) or maximum (dilate) of in over [x - half,
// x + half], for the x in [x0, x1) whose window lies inside the row; one
// pass per offset, so it vectorises.
template <bool kErode>
void minMaxRow(const std::uint8_t* __restrict in, int half, int x0, int x1, std::uint8_t* __restrict out) {
  auto pick = [](std::uint8_t a, std::uint8_t b) { return kErode ? std::min(a, b) : std::max(a, b); };
  for (int x = x0; x < x1; ++x) out[x] = in[x];
  for (int k = 1; k <= half; ++k)
    for (int x = x0; x < x1; ++x) out[x] = pick(out[x], pick(in[x - k], in[x + k]));
}

// dst = the minimum (erode) or maximum (dilate) of the binary src over a
// size x size square, the window cut at the image border (so the border
// neither erodes nor dilates, as cv::morphologyEx's default). Separable:
// a horizontal pass into tmp, then a vertical one. By hand because
// cv::morphologyEx builds a filter engine, and allocates, on every call.
template <bool kErode>
void squareMinMax(const cv::Mat& src, int size, cv::Mat& tmp, cv::Mat& dst) {
  const int w = src.cols;
  const int h = src.rows;
  const int half = size / 2;
  tmp.create(src.size(), CV_8UC1);
  dst.create(src.size(), CV_8UC1);
  auto pick = [](std::uint8_t a, std::uint8_t b) { return kErode ? std::min(a, b) : std::max(a, b); };
  // The columns whose window the border cuts, one by one.
  const int inner0 = std::min(half, w);
  const int inner1 = std::max(inner0, w - half);
  for (int y = 0; y < h; ++y) {
    const auto* in = src.ptr<std::uint8_t>(y);
    auto* out = tmp.ptr<std::uint8_t>(y);
    auto cut = [&](int x) {
      std::uint8_t v = in[x];
      for (int k = std::max(0, x - half); k <= std::min(w - 1, x + half); ++k) v = pick(v, in[k]);
      out[x] = v;
    };
    for (int x = 0; x < inner0; ++x) cut(x);
    minMaxRow<kErode>(in, half, inner0, inner1, out);
    for (int x = inner1; x < w; ++x) cut(x);
  }
  for (int y = 0; y < h; ++y) {
    auto* out = dst.ptr<std::uint8_t>(y);
    std::copy_n(tmp.ptr<std::uint8_t>(y), w, out);
    for (int k = std::max(0, y - half); k <= std::min(h - 1, y + half); ++k) {
      const auto* in = tmp.ptr<std::uint8_t>(k);
      for (int x = 0; x < w; ++x) out[x] = pick(out[x], in[x]);
    }
  }
}

// change = 255 where the score exceeds grow or the colour score 1.
void growCandidates(const float* __restrict score, const float* __restrict colour, float grow, int w,
                    std::uint8_t* __restrict change) {
  for (int x = 0; x < w; ++x) change[x] = (score[x] > grow) | (colour[x] > 1.0f) ? 255 : 0;
}
void growCandidates(const float* __restrict score, float grow, int w, std::uint8_t* __restrict change) {
  for (int x = 0; x < w; ++x) change[x] = score[x] > grow ? 255 : 0;
}

// row[x] = (1 - tx) * cells[x0] + tx * cells[x1]: a row of cell values
// interpolated along x at the columns' (x0, x1, tx).
void interpolateRow(const float* __restrict cells, const std::int32_t* __restrict x0,
                    const std::int32_t* __restrict x1, const float* __restrict tx, int w,
                    float* __restrict row) {
  for (int x = 0; x < w; ++x) row[x] = (1.0f - tx[x]) * cells[x0[x]] + tx[x] * cells[x1[x]];
}
// out[x] = (1 - ty) * r0[x] + ty * r1[x].
void blendRows(const float* __restrict r0, const float* __restrict r1, float ty, int w,
               float* __restrict out) {
  for (int x = 0; x < w; ++x) out[x] = (1.0f - ty) * r0[x] + ty * r1[x];
}

}  // namespace

RobustStereoDetector::RobustStereoDetector(const RobustAnomalyParams& params, DpStereo stereo)
    : params_(params), stereo_(std::move(stereo)) {}

Expected<RobustStereoDetector> RobustStereoDetector::create(const RobustAnomalyParams& params) {
  if (params.max_disparity < 0 || params.max_disparity > 255)
    return makeError("max disparity must be in 0..255 (0 = from the width), got " +
                     std::to_string(params.max_disparity));
  if (params.normalise.window < 3 || params.normalise.window > 31 || params.normalise.window % 2 == 0)
    return makeError("normalisation window must be odd, 3..31, got " +
                     std::to_string(params.normalise.window));
  if (!(params.normalise.sigma_floor > 0.0f && params.normalise.sigma_floor <= 64.0f))
    return makeError("normalisation sigma floor must be in (0, 64], got " +
                     std::to_string(params.normalise.sigma_floor));
  if (!(params.z_scale >= 1.0 && params.z_scale <= 64.0))
    return makeError("z scale must be in [1, 64], got " + std::to_string(params.z_scale));
  if (!(params.structure_threshold > 0.0 && params.structure_threshold <= 20.0))
    return makeError("structure threshold must be in (0, 20], got " +
                     std::to_string(params.structure_threshold));
  if (!(params.chroma_threshold >= 0.0 && params.chroma_threshold <= 2.0))
    return makeError("chroma threshold must be in [0, 2] (0 = off), got " +
                     std::to_string(params.chroma_threshold));
  if (params.chroma_min_sum < 0 || params.chroma_min_sum > 765)
    return makeError("chroma minimum R+G+B must be in 0..765, got " + std::to_string(params.chroma_min_sum));
  if (!(params.colour_threshold >= 0.0 && params.colour_threshold <= 765.0))
    return makeError("colour threshold must be in [0, 765] (0 = off), got " +
                     std::to_string(params.colour_threshold));
  if (!(params.brightness_threshold >= 0.0 && params.brightness_threshold <= 10.0))
    return makeError("brightness threshold must be in [0, 10] (0 = off), got " +
                     std::to_string(params.brightness_threshold));
  if (params.gain_cell < 2 || params.gain_cell > 128)
    return makeError("gain cell must be 2..128 pixels, got " + std::to_string(params.gain_cell));
  if (params.gain_median_cells < 1 || params.gain_median_cells > 15 || params.gain_median_cells % 2 == 0)
    return makeError("gain median must be odd, 1..15 cells, got " + std::to_string(params.gain_median_cells));
  for (const auto& [what, size] : {std::pair<const char*, int>{"score window", params.score_window},
                                   {"opening size", params.opening_size}})
    if (size < 1 || size > 127 || size % 2 == 0)
      return makeError(std::string(what) + " must be odd, 1..127, got " + std::to_string(size));
  if (!(params.seed_threshold >= 0.0 && params.seed_threshold <= 100.0))
    return makeError("seed threshold must be in [0, 100] (0 = off), got " +
                     std::to_string(params.seed_threshold));
  if (!(params.grow_threshold > 0.0 && params.grow_threshold <= 100.0) ||
      (params.seed_threshold > 0.0 && params.grow_threshold > params.seed_threshold))
    return makeError("grow threshold must be in (0, 100] and at most the seed threshold, got " +
                     std::to_string(params.grow_threshold));
  if (params.min_seed_pixels < 1)
    return makeError("minimum seed pixels must be >= 1, got " + std::to_string(params.min_seed_pixels));
  if (!(params.agreement_threshold >= 0.0 && params.agreement_threshold <= 100.0))
    return makeError("agreement threshold must be in [0, 100] (0 = off), got " +
                     std::to_string(params.agreement_threshold));
  if (params.agreement_dilate < 1 || params.agreement_dilate > 127 || params.agreement_dilate % 2 == 0)
    return makeError("agreement dilation must be odd, 1..127, got " +
                     std::to_string(params.agreement_dilate));
  if (!(params.agreed_seed_threshold >= params.grow_threshold && params.agreed_seed_threshold <= 100.0))
    return makeError("agreed seed threshold must be in [grow threshold, 100], got " +
                     std::to_string(params.agreed_seed_threshold));
  if (params.agreed_min_seed_pixels < 1)
    return makeError("agreed minimum seed pixels must be >= 1, got " +
                     std::to_string(params.agreed_min_seed_pixels));
  if (!(params.upright_min_aspect >= 0.0 && params.upright_min_aspect <= 100.0))
    return makeError("upright minimum aspect must be in [0, 100] (0 = off), got " +
                     std::to_string(params.upright_min_aspect));
  if (params.upright_min_rows < 1)
    return makeError("upright minimum rows must be >= 1, got " + std::to_string(params.upright_min_rows));
  if (!(params.upright_min_mean >= 0.0 && params.upright_min_mean <= 100.0))
    return makeError("upright minimum mean score must be in [0, 100], got " +
                     std::to_string(params.upright_min_mean));
  if (!(params.texture_threshold >= 0.0 && params.texture_threshold <= 10.0))
    return makeError("texture threshold must be in [0, 10] (0 = off), got " +
                     std::to_string(params.texture_threshold));
  if (!(params.texture_offset >= 0.0 && params.texture_offset <= 255.0))
    return makeError("texture offset must be in [0, 255], got " + std::to_string(params.texture_offset));
  if (!(params.texture_floor > 0.0 && params.texture_floor <= 10.0))
    return makeError("texture floor must be in (0, 10], got " + std::to_string(params.texture_floor));
  if (params.wrap_columns < 0 || params.wrap_columns > 1024)
    return makeError("wrap columns must be in 0..1024 (0 = the disparity bound), got " +
                     std::to_string(params.wrap_columns));
  if (params.min_blob_area < 0)
    return makeError("minimum blob area must be >= 0, got " + std::to_string(params.min_blob_area));
  // Validate the DP costs at the largest range this detector may be given.
  auto stereo =
      DpStereo::create(symmetricRange(params.stereo, params.max_disparity > 0 ? params.max_disparity : 32));
  if (!stereo) return stereo.error();
  return RobustStereoDetector(params, std::move(stereo).value());
}

void RobustStereoDetector::setMaxDisparity(int pixels) {
  params_.max_disparity = std::clamp(pixels, 1, 255);
}

void RobustStereoDetector::setUp(const cv::Mat& image) {
  CV_Assert(image.type() == CV_8UC3 || image.type() == CV_8UC1);
  CV_Assert(image.cols >= params_.normalise.window && image.rows >= 1);
  ensureSymmetricRange(stereo_, active_max_disparity_, params_.stereo, params_.max_disparity, image.cols);
  // The seam's columns, as wide as the DP's range unless configured.
  wrap_ = params_.azimuth_wrap
              ? std::min(image.cols, params_.wrap_columns > 0 ? params_.wrap_columns : active_max_disparity_)
              : 0;
  if (!normaliser_ || normaliser_->width() != image.cols || normaliser_->height() != image.rows) {
    normaliser_.emplace(image.cols, image.rows, params_.normalise);  // parameters checked by create()
    blob_stack_.reserve(image.total());
    blob_pixels_.reserve(image.total());
  }
  const cv::Size size = image.size();
  pair_score_.create(size, CV_32FC1);
  pair_colour_.create(size, CV_32FC1);
  evidence_.create(size, CV_8UC1);
  log_ratio_.create(size, CV_32FC1);
  gain_.create(size, CV_32FC1);
  gain_k_.create(size, CV_32FC1);
  disparity_.create(size, CV_16SC1);
  occluded_.create(size, CV_8UC1);
  if (wrap_ > 0) {
    wrap_disparity_.create(image.rows, image.cols + 2 * wrap_, CV_16SC1);
    wrap_occluded_.create(image.rows, image.cols + 2 * wrap_, CV_8UC1);
  }
  const int cell = params_.gain_cell;
  const auto cells =
      static_cast<std::size_t>(((image.cols + cell - 1) / cell) * ((image.rows + cell - 1) / cell));
  cell_values_.reserve(std::max(static_cast<std::size_t>(cell * cell), cells));
  cell_median_.resize(cells);
  cell_gain_.resize(cells);
  cell_gain_k_.resize(cells);
  neighbourhood_.reserve(static_cast<std::size_t>(params_.gain_median_cells * params_.gain_median_cells));
  const auto columns = static_cast<std::size_t>(image.cols);
  gain_x0_.resize(columns);
  gain_x1_.resize(columns);
  gain_tx_.resize(columns);
  gain_rows_.resize(2 * static_cast<std::size_t>((image.rows + cell - 1) / cell) * columns);
  change_.create(size, CV_8UC1);
  combined_.create(size, CV_32FC1);
  combined_colour_.create(size, CV_32FC1);
  pair_rows_.resize(static_cast<std::size_t>(kPairSlots) * static_cast<std::size_t>(image.cols));
  partner_.resize(static_cast<std::size_t>(image.cols));
  live_row_.resize(static_cast<std::size_t>(image.cols));
}

void RobustStereoDetector::prepareImage(const cv::Mat& image, Prepared& out, bool live_side,
                                        bool reference_side) {
  CV_Assert(normaliser_ && image.cols == normaliser_->width() && image.rows == normaliser_->height());
  splitPlanes(image, out.planes);
  toGrey(out.planes, image.channels(), out.grey);
  if (params_.texture_threshold > 0.0)
    normaliser_->apply(out.grey, out.z, out.contrast, static_cast<float>(params_.texture_offset),
                       static_cast<float>(params_.texture_floor));
  else
    normaliser_->apply(out.grey, out.z);
  out.z.convertTo(out.z8, CV_8U, params_.z_scale, 128.0);
  if (wrap_ > 0) wrapColumns(out.z8, wrap_, out.wrapped);
  if (live_side) {
    out.packed.create(image.size(), CV_32SC1);
    for (int y = 0; y < image.rows; ++y) {
      auto* packed = out.packed.ptr<std::uint32_t>(y);
      if (image.channels() == 3)
        packRow(planeRow(out.planes, image.rows, 0, y), planeRow(out.planes, image.rows, 1, y),
                planeRow(out.planes, image.rows, 2, y), image.cols, packed);
      else
        packRow(planeRow(out.planes, image.rows, 0, y), image.cols, packed);
    }
  }
  if (reference_side && image.channels() == 3 && params_.chroma_neighbourhood)
    toChroma(out.planes, params_.chroma_min_sum, out.chroma);
}

// The gain field G (see RobustAnomalyParams::brightness_threshold) from the
// log ratios of the matched pairs: cell medians, then a median over
// neighbouring cells, then bilinear between cell centres. Allocation-free
// (the vectors are sized in prepare()).
void RobustStereoDetector::estimateGain() {
  const int w = log_ratio_.cols;
  const int h = log_ratio_.rows;
  const int cell = params_.gain_cell;
  const int gw = (w + cell - 1) / cell;
  const int gh = (h + cell - 1) / cell;
  const float kNone = std::numeric_limits<float>::quiet_NaN();
  // Cell medians from a histogram of the log ratio (kGainBins bins over
  // [-kGainRange, kGainRange], linear within the bin): nth_element over
  // every cell's values was most of the colour test's time (measured: the
  // bracketed call 1.8x the structure-only one).
  constexpr int kGainBins = 128;
  constexpr float kGainRange = 3.0f;
  constexpr float kBinWidth = 2.0f * kGainRange / static_cast<float>(kGainBins);
  constexpr float kInvBinWidth = 1.0f / kBinWidth;
  std::array<int, kGainBins> histogram{};
  for (int cy = 0; cy < gh; ++cy)
    for (int cx = 0; cx < gw; ++cx) {
      histogram.fill(0);
      int count = 0;
      for (int y = cy * cell; y < std::min(h, (cy + 1) * cell); ++y) {
        const auto* l = log_ratio_.ptr<float>(y);
        for (int x = cx * cell; x < std::min(w, (cx + 1) * cell); ++x) {
          if (std::isnan(l[x])) continue;
          const int bin =
              static_cast<int>((std::clamp(l[x], -kGainRange, kGainRange) + kGainRange) * kInvBinWidth);
          ++histogram[static_cast<std::size_t>(std::min(bin, kGainBins - 1))];
          ++count;
        }
      }
      float median = kNone;
      if (count * 4 >= cell * cell) {  // a quarter matched at least
        const float half = 0.5f * static_cast<float>(count);
        int below = 0;
        for (int b = 0; b < kGainBins; ++b) {
          const int in = histogram[static_cast<std::size_t>(b)];
          if (static_cast<float>(below + in) >= half) {
            const float t = in > 0 ? (half - static_cast<float>(below)) / static_cast<float>(in) : 0.5f;
            median = -kGainRange + (static_cast<float>(b) + t) * kBinWidth;
            break;
          }
          below += in;
        }
      }
      cell_median_[static_cast<std::size_t>(cy * gw + cx)] = median;
    }
  // The median of all cells: the fallback where a neighbourhood matched
  // nothing (a global dimming still applies there).
  float global = 0.0f;
  cell_values_.clear();
  for (const float v : cell_median_)
    if (!std::isnan(v)) cell_values_.push_back(v);
  if (!cell_values_.empty()) {
    const auto mid = cell_values_.begin() + static_cast<std::ptrdiff_t>(cell_values_.size() / 2);
    std::nth_element(cell_values_.begin(), mid, cell_values_.end());
    global = *mid;
  }
  const int r = params_.gain_median_cells / 2;
  const auto support_log = static_cast<float>(params_.gain_support_log);
  for (int cy = 0; cy < gh; ++cy)
    for (int cx = 0; cx < gw; ++cx) {
      neighbourhood_.clear();
      for (int dy = -r; dy <= r; ++dy) {
        const int ny = cy + dy;
        if (ny < 0 || ny >= gh) continue;
        for (int dx = -r; dx <= r; ++dx) {
          const int nx = ((cx + dx) % gw + gw) % gw;  // azimuth wraps
          const float v = cell_median_[static_cast<std::size_t>(ny * gw + nx)];
          if (!std::isnan(v)) neighbourhood_.push_back(v);
        }
      }
      float g = global;  // nothing matched around: the image's overall gain
      const float own = cell_median_[static_cast<std::size_t>(cy * gw + cx)];
      int support = -1;  // the cell itself is in the neighbourhood
      if (!std::isnan(own))
        for (const float v : neighbourhood_) support += std::abs(v - own) <= support_log ? 1 : 0;
      if (support >= params_.gain_support_cells) {
        g = own;
      } else if (!neighbourhood_.empty()) {
        const auto mid = neighbourhood_.begin() + static_cast<std::ptrdiff_t>(neighbourhood_.size() / 2);
        std::nth_element(neighbourhood_.begin(), mid, neighbourhood_.end());
        g = *mid;
      }
      cell_gain_[static_cast<std::size_t>(cy * gw + cx)] = g;
      cell_gain_k_[static_cast<std::size_t>(cy * gw + cx)] = std::exp(-g);
    }
  // Only what the enabled tests read: G for the brightness term, e^-G for
  // the colour test (two bilinear passes over the image otherwise).
  const bool with_gain = params_.brightness_threshold > 0.0;
  const bool with_k = params_.colour_threshold > 0.0;
  // Bilinear: along x within each row of cells first (the columns' x0, x1
  // and tx are the same in every row, and one cell row serves all the image
  // rows between its centre and the next), then between the two cell rows;
  // the same products and sums as the one expression per pixel it was.
  const float inv_cell = 1.0f / static_cast<float>(cell);
  const auto wz = static_cast<std::size_t>(w);
  std::int32_t* col_x0 = gain_x0_.data();
  std::int32_t* col_x1 = gain_x1_.data();
  float* col_tx = gain_tx_.data();
  for (int x = 0; x < w; ++x) {
    float fx = (static_cast<float>(x) + 0.5f) * inv_cell - 0.5f;
    if (fx < 0.0f) fx += static_cast<float>(gw);
    const int x0 = std::min(static_cast<int>(fx), gw - 1);
    col_x0[x] = x0;
    col_x1[x] = (x0 + 1) % gw;
    col_tx[x] = fx - static_cast<float>(x0);
  }
  // gh rows of G, then gh rows of e^-G.
  auto cellRow = [&](bool k, int gy) {
    return gain_rows_.data() + static_cast<std::size_t>((k ? gh : 0) + gy) * wz;
  };
  for (int gy = 0; gy < gh; ++gy) {
    const auto offset = static_cast<std::size_t>(gy * gw);
    if (with_gain) interpolateRow(cell_gain_.data() + offset, col_x0, col_x1, col_tx, w, cellRow(false, gy));
    if (with_k) interpolateRow(cell_gain_k_.data() + offset, col_x0, col_x1, col_tx, w, cellRow(true, gy));
  }
  for (int y = 0; y < h; ++y) {
    const float fy =
        std::clamp((static_cast<float>(y) + 0.5f) * inv_cell - 0.5f, 0.0f, static_cast<float>(gh - 1));
    const int y0 = std::min(static_cast<int>(fy), gh - 1);
    const int y1 = std::min(y0 + 1, gh - 1);
    const float ty = fy - static_cast<float>(y0);
    if (with_gain) blendRows(cellRow(false, y0), cellRow(false, y1), ty, w, gain_.ptr<float>(y));
    if (with_k) blendRows(cellRow(true, y0), cellRow(true, y1), ty, w, gain_k_.ptr<float>(y));
  }
}

void RobustStereoDetector::matchRows(const Prepared& live, const Prepared& reference, int row0, int row1) {
  // Reference as the left image (docs/algorithms.md §6): d per reference
  // pixel, its partner at x - d in the live image. Views of the rows: the
  // DP's buffers depend on the width only, so a band allocates nothing.
  if (wrap_ > 0) {
    // Over the seam: the DP on both images extended by wrap_ columns from
    // the other side, its output cropped back to the panorama's columns
    // (partners beyond the border wrap, partnerRow). The other stages run
    // on the panorama itself: the normalisation wraps by itself, and the
    // window means, the opening and the blobs are cut at the border as
    // before (extending every stage cost 9 % of the time, not 4.5 %).
    cv::Mat disparity = wrap_disparity_.rowRange(row0, row1);
    cv::Mat occluded = wrap_occluded_.rowRange(row0, row1);
    stereo_.compute(reference.wrapped.rowRange(row0, row1), live.wrapped.rowRange(row0, row1), disparity,
                    occluded);
    const int w = live.z.cols;
    disparity.colRange(wrap_, wrap_ + w).copyTo(disparity_.rowRange(row0, row1));
    occluded.colRange(wrap_, wrap_ + w).copyTo(occluded_.rowRange(row0, row1));
  } else {
    cv::Mat disparity = disparity_.rowRange(row0, row1);
    cv::Mat occluded = occluded_.rowRange(row0, row1);
    stereo_.compute(reference.z8.rowRange(row0, row1), live.z8.rowRange(row0, row1), disparity, occluded);
  }
}

void RobustStereoDetector::changeAgainst(const Prepared& live, const Prepared& reference, cv::Mat& change) {
  const int h = live.z.rows;
  const int w = live.z.cols;
  matchRows(live, reference, 0, h);
  if ((params_.brightness_threshold > 0.0 || params_.colour_threshold > 0.0) && !reuse_gain_) {
    // Log ratio of every matched pair, at the live pixel.
    for (int y = 0; y < h; ++y) {
      const auto* gr = reference.grey.ptr<std::uint8_t>(y);
      const auto* gl = live.grey.ptr<std::uint8_t>(y);
      const auto* d = disparity_.ptr<std::int16_t>(y);
      const auto* occ = occluded_.ptr<std::uint8_t>(y);
      auto* lr = log_ratio_.ptr<float>(y);
      std::fill(lr, lr + w, std::numeric_limits<float>::quiet_NaN());
      for (int x = 0; x < w; ++x) {
        if (occ[x] != 0) continue;
        const int xl = wrapColumn(x - d[x], w);
        lr[xl] = kLogOffset[gl[xl]] - kLogOffset[gr[x]];
      }
    }
    estimateGain();
  }
  if (live.planes.rows == 3 * h)
    scorePairs<3>(live, reference, 0, h, false);
  else
    scorePairs<1>(live, reference, 0, h, false);
  boxMean(pair_score_, params_.score_window, column_sum_, score_);
  change.create(live.z.size(), CV_8UC1);
  if (!hysteresis()) {
    cv::compare(score_, 1.0, change, cv::CMP_GT);
    return;
  }
  const auto grow = static_cast<float>(params_.grow_threshold);
  const bool colour = params_.colour_threshold > 0.0;
  if (colour) boxMean(pair_colour_, params_.score_window, column_sum_, colour_score_);
  for (int y = 0; y < h; ++y) {
    // The colour test on its window mean alone: requiring the pixel's own
    // pair as well trimmed the object's rim but dropped the live pixels the
    // DP left unmatched inside objects (measured: corridor total 0.13 ->
    // 0.20).
    if (colour)
      growCandidates(score_.ptr<float>(y), colour_score_.ptr<float>(y), grow, w, change.ptr<std::uint8_t>(y));
    else
      growCandidates(score_.ptr<float>(y), grow, w, change.ptr<std::uint8_t>(y));
  }
}

void RobustStereoDetector::disagreementRows(const Prepared& reference, const Prepared& other, int row0,
                                            int row1, cv::Mat& disagreement) {
  const int h = reference.z.rows;
  const cv::Size size = reference.z.size();
  disagreement.create(size, CV_8UC1);
  disagreement_score_.create(size, CV_32FC1);
  agreement_tmp_.create(size, CV_8UC1);  // views of these: compare() and the dilation allocate nothing
  morph_tmp_.create(size, CV_8UC1);
  // What rows [row0, row1] depend on: the dilation's rows, the window
  // means' below them, and a row more for the DP's vertical presmoothing.
  // Each stage cuts its window at the band's edges as at the image's, so
  // the rows inside the margins are the whole image's bit for bit
  // (RobustAnomaly.TheDisagreementOfSomeRowsIsTheWholeMapsThere).
  const int margin = params_.agreement_dilate / 2 + params_.score_window / 2 + 1;
  const bool any = row0 <= row1;  // none: no pixel may seed, the map is all 0
  const int band0 = any ? std::max(0, row0 - margin) : 0;
  const int band1 = any ? std::min(h, row1 + 1 + margin) : 0;
  auto clearOutside = [&] {
    for (int y = 0; y < h; ++y)
      if (!any || y < row0 || y > row1)
        std::fill_n(disagreement.ptr<std::uint8_t>(y), size.width, std::uint8_t{0});
  };
  if (!any) {
    clearOutside();
    return;
  }
  matchRows(other, reference, band0, band1);
  // The score alone: no gain field (the colour test only grows blobs), no
  // evidence; the live view's score_ and evidence_ stay as they are.
  if (other.planes.rows == 3 * h)
    scorePairs<3>(other, reference, band0, band1, true);
  else
    scorePairs<1>(other, reference, band0, band1, true);
  cv::Mat score = disagreement_score_.rowRange(band0, band1);
  boxMean(pair_score_.rowRange(band0, band1), params_.score_window, column_sum_, score);
  cv::Mat above = agreement_tmp_.rowRange(band0, band1);
  cv::compare(score, params_.agreement_threshold, above, cv::CMP_GT);
  cv::Mat tmp = morph_tmp_.rowRange(band0, band1);
  cv::Mat out = disagreement.rowRange(band0, band1);
  squareMinMax<false>(above, params_.agreement_dilate, tmp, out);
  clearOutside();  // the margins' rows too: their windows were cut at the band
}

void RobustStereoDetector::bracketedChange() {
  const Prepared& live = prepared_[0];
  reuse_gain_ = false;
  changeAgainst(live, prepared_[2], change_other_);
  // Both references were taught under the same light: the gain field of the
  // live frame against the first serves the second (it was 10 % of the
  // bracketed call's time).
  reuse_gain_ = true;
  if (hysteresis()) {
    score_.copyTo(combined_);  // same size and type: no allocation
    if (colourSeeds()) colour_score_.copyTo(combined_colour_);
  }
  changeAgainst(live, prepared_[1], change_);  // last, so score() is against the reference
  reuse_gain_ = false;
  // An anomaly differs from both references; what differs from one only is
  // that reference's misalignment or parallax.
  cv::bitwise_and(change_, change_other_, change_);
  if (hysteresis())
    for (int y = 0; y < combined_.rows; ++y) {
      auto* c = combined_.ptr<float>(y);
      const auto* s = score_.ptr<float>(y);
      for (int x = 0; x < combined_.cols; ++x) c[x] = std::min(c[x], s[x]);
      if (!colourSeeds()) continue;
      auto* cc = combined_colour_.ptr<float>(y);
      const auto* cs = colour_score_.ptr<float>(y);
      for (int x = 0; x < combined_.cols; ++x) cc[x] = std::min(cc[x], cs[x]);
    }
}

bool RobustStereoDetector::scoresAsSeed(const float* combined, int p, float level) const {
  return combined[p] > level || (colourSeeds() && combined_colour_.ptr<float>(0)[p] >
                                                      static_cast<float>(params_.colour_seed_threshold));
}

int RobustStereoDetector::seedRows() const {
  return std::max(0, change_.rows - params_.ignore_bottom_rows);
}

void RobustStereoDetector::openCandidates(cv::Mat& mask) {
  mask.create(change_.size(), CV_8UC1);
  const int seed_rows = seedRows();  // rows that may seed
  if (!hysteresis() || !params_.grow_into_bottom_rows)
    for (int y = seed_rows; y < change_.rows; ++y)
      std::fill(change_.ptr<std::uint8_t>(y), change_.ptr<std::uint8_t>(y) + change_.cols, std::uint8_t{0});
  if (params_.opening_size > 1) {
    squareMinMax<true>(change_, params_.opening_size, morph_tmp_, opened_);
    squareMinMax<false>(opened_, params_.opening_size, morph_tmp_, mask);
  } else {
    change_.copyTo(mask);
  }
}

bool RobustStereoDetector::upright(const cv::Mat& combined, int w) const {
  if (params_.upright_min_aspect <= 0.0 || blob_pixels_.empty()) return false;
  // Rows and columns spanned; across the seam the columns also counted
  // from the panorama's middle, the narrower span being the blob's.
  int y0 = std::numeric_limits<int>::max();
  int y1 = -1;
  int x0 = std::numeric_limits<int>::max();
  int x1 = -1;
  int u0 = std::numeric_limits<int>::max();
  int u1 = -1;
  double sum = 0.0;
  const auto* c = combined.ptr<float>(0);
  for (const int p : blob_pixels_) {
    const int x = p % w;
    const int y = p / w;
    const int u = (x + w / 2) % w;
    y0 = std::min(y0, y);
    y1 = std::max(y1, y);
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    u0 = std::min(u0, u);
    u1 = std::max(u1, u);
    sum += c[p];
  }
  const int rows = y1 - y0 + 1;
  const int columns = (params_.azimuth_wrap ? std::min(x1 - x0, u1 - u0) : x1 - x0) + 1;
  return rows >= params_.upright_min_rows &&
         static_cast<double>(rows) >= params_.upright_min_aspect * static_cast<double>(columns) &&
         sum >= params_.upright_min_mean * static_cast<double>(blob_pixels_.size());
}

void RobustStereoDetector::filterBlobs(const cv::Mat& combined, const cv::Mat& disagreement, cv::Mat& mask) {
  const int seed_rows = seedRows();
  if (params_.min_blob_area <= 1 && !hysteresis()) return;
  const bool agreed = hysteresis() && !disagreement.empty();
  if (agreed)
    CV_Assert(disagreement.type() == CV_8UC1 && disagreement.size() == mask.size() &&
              disagreement.isContinuous());
  // Drop 8-connected blobs smaller than min_blob_area: flood fill with the
  // member stacks (reserved at the image size, so nothing allocates). 255 =
  // not yet visited, 1 = in the blob being filled.
  const int w = mask.cols;
  const int h = mask.rows;
  std::uint8_t* m = mask.data;
  CV_Assert(mask.isContinuous());
  // A blob across the seam is one blob (the panorama wraps in azimuth): cut
  // there, each part needed its own seeds.
  const bool wrap_blobs = params_.azimuth_wrap && w >= 3;
  for (int start = 0; start < w * h; ++start) {
    if (m[start] != 255) continue;
    blob_stack_.clear();
    blob_pixels_.clear();
    blob_stack_.push_back(start);
    m[start] = 1;
    while (!blob_stack_.empty()) {
      const int p = blob_stack_.back();
      blob_stack_.pop_back();
      blob_pixels_.push_back(p);
      const int px = p % w;
      const int py = p / w;
      for (int dy = -1; dy <= 1; ++dy) {
        const int qy = py + dy;
        if (qy < 0 || qy >= h) continue;
        for (int dx = -1; dx <= 1; ++dx) {
          int qx = px + dx;
          if (wrap_blobs) {
            qx = qx < 0 ? w - 1 : qx >= w ? 0 : qx;
          } else if (qx < 0 || qx >= w) {
            continue;
          }
          const int q = qy * w + qx;
          if (m[q] != 255) continue;
          m[q] = 1;
          blob_stack_.push_back(q);
        }
      }
    }
    int evidence = 0;
    for (const int p : blob_pixels_) evidence += evidence_.data[p] != 0 ? 1 : 0;
    int seeds = 0;
    if (hysteresis()) {
      const auto seed = static_cast<float>(params_.seed_threshold);
      const auto* c = combined.ptr<float>(0);
      CV_Assert(combined.isContinuous());
      const int seed_end = seed_rows * w;
      // With the references' disagreement, seeds only where they agree:
      // there a difference from both is not parallax that the pair itself
      // already shows.
      const std::uint8_t* dis = agreed ? disagreement.data : nullptr;
      const float level = agreed ? static_cast<float>(params_.agreed_seed_threshold) : seed;
      for (const int p : blob_pixels_)
        seeds += p < seed_end && (dis == nullptr || dis[p] == 0) && scoresAsSeed(c, p, level) ? 1 : 0;
    }
    const auto area = static_cast<int>(blob_pixels_.size());
    const int min_seeds = agreed ? params_.agreed_min_seed_pixels : params_.min_seed_pixels;
    // Upright blobs with both references only: with one (detect()) the
    // parallax of a real stereo pair leaves upright blobs too (Tsukuba's:
    // 200 px more beyond the pasted box, MiddleburyPastedBoxIsPartlyFound).
    const bool seeded = !hysteresis() || seeds >= min_seeds || (agreed && upright(combined, w));
    const bool keep =
        area >= params_.min_blob_area && seeded &&
        static_cast<double>(evidence) >= params_.min_evidence_fraction * static_cast<double>(area);
    for (const int p : blob_pixels_) m[p] = keep ? 2 : 0;
  }
  for (int i = 0; i < w * h; ++i) m[i] = m[i] == 2 ? 255 : 0;
}

void RobustStereoDetector::detect(const cv::Mat& live, const cv::Mat& reference, cv::Mat& mask) {
  CV_Assert(live.type() == reference.type() && live.size() == reference.size());
  setUp(live);
  prepareImage(live, prepared_[0], true, false);
  prepareImage(reference, prepared_[1], false, true);
  reuse_gain_ = false;
  changeAgainst(prepared_[0], prepared_[1], change_);
  if (colourSeeds()) colour_score_.copyTo(combined_colour_);
  openCandidates(mask);
  filterBlobs(score_, cv::Mat(), mask);
}

void RobustStereoDetector::referenceDisagreement(const cv::Mat& reference, const cv::Mat& other_reference,
                                                 cv::Mat& disagreement) {
  referenceDisagreementRows(reference, other_reference, 0, reference.rows - 1, disagreement);
}

void RobustStereoDetector::referenceDisagreementRows(const cv::Mat& reference, const cv::Mat& other_reference,
                                                     int row0, int row1, cv::Mat& disagreement) {
  if (!agreement()) {
    disagreement.release();
    return;
  }
  CV_Assert(other_reference.type() == reference.type() && other_reference.size() == reference.size());
  // The other reference in the live view's place: this method's own score
  // of what differs between the two taught views.
  setUp(reference);
  prepareImage(reference, prepared_[1], false, true);
  prepareImage(other_reference, prepared_[2], true, false);
  disagreementRows(prepared_[1], prepared_[2], std::max(row0, 0), std::min(row1, reference.rows - 1),
                   disagreement);
}

void RobustStereoDetector::prepareBracketed(const cv::Mat& live, const cv::Mat& reference,
                                            const cv::Mat& other_reference, bool other_as_live) {
  CV_Assert(live.type() == reference.type() && live.size() == reference.size());
  CV_Assert(other_reference.type() == reference.type() && other_reference.size() == reference.size());
  setUp(live);
  prepareImage(live, prepared_[0], true, false);
  prepareImage(reference, prepared_[1], false, true);
  prepareImage(other_reference, prepared_[2], other_as_live, true);
}

void RobustStereoDetector::detectBracketed(const cv::Mat& live, const cv::Mat& reference,
                                           const cv::Mat& other_reference, cv::Mat& mask) {
  if (!agreement()) {
    detectBracketedGiven(live, reference, other_reference, cv::Mat(), mask);
    return;
  }
  // Each image prepared once: the other reference is the live side of the
  // references' disagreement too.
  prepareBracketed(live, reference, other_reference, true);
  bracketedChange();
  openCandidates(mask);
  // The disagreement only decides which pixels may seed: those above the
  // agreed level in the opened candidates. Rows without one need none of
  // it (in most frames, none at all): the map of just the rows from the
  // first such pixel to the last keeps every blob's seeds as the whole
  // map's (RobustAnomaly.SeedsOnlyWhereTheReferencesAgree compares the two).
  const auto level = static_cast<float>(params_.agreed_seed_threshold);
  const auto* c = combined_.ptr<float>(0);
  CV_Assert(combined_.isContinuous() && mask.isContinuous());
  int first = 0;  // rows [first, last]; none while last < first
  int last = -1;
  for (int y = 0; y < seedRows(); ++y) {
    bool any = false;
    for (int p = y * mask.cols; p < (y + 1) * mask.cols; ++p)
      any |= mask.data[p] != 0 && scoresAsSeed(c, p, level);
    if (!any) continue;
    if (last < first) first = y;
    last = y;
  }
  disagreementRows(prepared_[1], prepared_[2], first, last, disagreement_);
  filterBlobs(combined_, disagreement_, mask);
}

void RobustStereoDetector::detectBracketedGiven(const cv::Mat& live, const cv::Mat& reference,
                                                const cv::Mat& other_reference, const cv::Mat& disagreement,
                                                cv::Mat& mask) {
  CV_Assert(disagreement.empty() || (disagreement.type() == CV_8UC1 && disagreement.size() == live.size()));
  prepareBracketed(live, reference, other_reference, false);
  bracketedChange();
  openCandidates(mask);
  filterBlobs(combined_, agreement() ? disagreement : cv::Mat(), mask);
}

}  // namespace vigil::dsp
