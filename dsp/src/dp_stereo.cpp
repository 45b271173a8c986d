#include "vigil/dsp/dp_stereo.hpp"

#include <algorithm>
#include <bit>
#include <climits>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>

namespace vigil::dsp {

DpStereoParams symmetricRange(const DpStereoParams& costs, int max_disparity) {
  DpStereoParams p = costs;
  p.min_disparity = -max_disparity;
  p.max_disparity = max_disparity;
  return p;
}

int defaultAnomalyDisparity(int width) {
  return std::clamp(static_cast<int>(std::lround(width / 22.5)), 1, 255);
}

void ensureSymmetricRange(DpStereo& stereo, int& active_max_disparity, const DpStereoParams& costs,
                          int configured_max_disparity, int width) {
  const int wanted = configured_max_disparity > 0 ? configured_max_disparity : defaultAnomalyDisparity(width);
  if (wanted == active_max_disparity) return;
  auto rebuilt = DpStereo::create(symmetricRange(costs, wanted));
  if (!rebuilt) CV_Error(cv::Error::StsBadArg, rebuilt.error().message);
  stereo = std::move(rebuilt).value();
  active_max_disparity = wanted;
}

namespace {

// Sixteen scanlines run through the DP side by side, one per byte lane of a
// 16-byte vector (GCC/Clang vector extensions: SSE2 or NEON). All rows share
// the grid's geometry, so every anti-diagonal is a run of full vectors with
// no per-row bounds. Path costs are int16 in two 8-lane halves: the even
// rows and the odd rows, which is how a byte vector widens without shuffles
// (mask and shift), and how the two halves' uint8 codes pack back (byte l =
// row l). 32-byte generic vectors are not used: GCC scalarises their
// comparisons without AVX.
constexpr int kLanes = 16;
constexpr int kHalf = kLanes / 2;
using U8v = std::uint8_t __attribute__((vector_size(16)));
using I16v = std::int16_t __attribute__((vector_size(16)));
using U16v = std::uint16_t __attribute__((vector_size(16)));
static_assert(std::endian::native == std::endian::little, "byte lane l = row l needs little-endian lanes");

// Path costs live in int16. Unreached cells start here; one step never adds
// more than a truncated cost or an occlusion, and the per-row renormalisation
// keeps reached cells far below it (see create()).
constexpr std::int16_t kInf = 0x3FFF;
constexpr int kRenormPeriod = 16;  // anti-diagonals between renormalisations

// Backtrack codes: how the path entered the cell.
constexpr std::uint8_t kMatch = 0;
constexpr std::uint8_t kLeftOccluded = 1;   // from (i-1, j): left pixel i-1 unmatched
constexpr std::uint8_t kRightOccluded = 2;  // from (i, j-1): right pixel j-1 unmatched
constexpr std::uint8_t kStart = 3;          // border cell, free start

std::size_t sz(int v) {
  return static_cast<std::size_t>(v);
}

template <typename V>
inline V load(const void* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}
template <typename V>
inline void store(void* p, const V& v) {
  std::memcpy(p, &v, sizeof(V));
}

inline U8v vmin(U8v a, U8v b) {
  return a < b ? a : b;
}
inline U8v vmax(U8v a, U8v b) {
  return a > b ? a : b;
}
inline I16v vmin(I16v a, I16v b) {
  return a < b ? a : b;
}
// Rows 0, 2, .. 14 and rows 1, 3, .. 15 of a byte vector, as int16.
inline I16v evenRows(U8v v) {
  return std::bit_cast<I16v>(std::bit_cast<U16v>(v) & static_cast<std::uint16_t>(0xFF));
}
inline I16v oddRows(U8v v) {
  return std::bit_cast<I16v>(std::bit_cast<U16v>(v) >> 8);
}
// Where row `lane` sits in a cell of two int16 halves.
constexpr int halfIndex(int lane) {
  return (lane & 1) * kHalf + (lane >> 1);
}
// max(a - b, 0) on bytes, without widening.
inline U8v subSat(U8v a, U8v b) {
  return vmax(a, b) - b;
}
// Rounded mean of two bytes, without widening.
inline U8v avgUp(U8v a, U8v b) {
  return static_cast<U8v>((a >> 1) + (b >> 1) + ((a | b) & 1));
}
inline I16v splat(std::int16_t v) {
  return I16v{} + v;
}

// Padding of the per-column sample arrays on each side: diagonal cells that
// are off the image (garbage cells beyond the grid's end, i = 0 or j = 0
// cells whose match predecessor is unreached) read here safely.
int sampleGuard(int nk) {
  return nk + 4;
}

}  // namespace

void fillOcclusionsFromBackground(cv::Mat& disparity, const cv::Mat& occluded) {
  CV_Assert(disparity.type() == CV_16SC1 && occluded.type() == CV_8UC1 &&
            disparity.size() == occluded.size());
  const int w = disparity.cols;
  for (int y = 0; y < disparity.rows; ++y) {
    auto* d = disparity.ptr<std::int16_t>(y);
    const auto* o = occluded.ptr<std::uint8_t>(y);
    int x = 0;
    while (x < w) {
      if (o[x] == 0) {
        ++x;
        continue;
      }
      const int begin = x;
      while (x < w && o[x] != 0) ++x;
      // Run [begin, x): an occlusion shows the background next to it (S&S
      // 2002 §5.1), which is the side with the smaller disparity.
      const bool has_left = begin > 0;
      const bool has_right = x < w;
      std::int16_t fill = 0;
      if (has_left && has_right)
        fill = std::min(d[begin - 1], d[x]);
      else if (has_left)
        fill = d[begin - 1];
      else if (has_right)
        fill = d[x];
      for (int i = begin; i < x; ++i) d[i] = fill;
    }
  }
}

DpStereo::DpStereo(const DpStereoParams& params)
    : params_(params),
      lo_(std::min(params.min_disparity, 0)),
      hi_(std::max(params.max_disparity, 0)),
      nk_(hi_ - lo_ + 1),
      pmax_((nk_ + 1) / 2) {
  if (params.presmooth_sigma > 0.0) {
    const double g = std::exp(-1.0 / (2.0 * params.presmooth_sigma * params.presmooth_sigma));
    smooth_side_ = static_cast<int>(std::lround(256.0 * g / (1.0 + 2.0 * g)));
  }
}

Expected<DpStereo> DpStereo::create(const DpStereoParams& params) {
  if (params.max_disparity < params.min_disparity)
    return makeError("max disparity " + std::to_string(params.max_disparity) + " is below min disparity " +
                     std::to_string(params.min_disparity));
  if (params.max_disparity - params.min_disparity > 255 || params.max_disparity > 255 ||
      params.min_disparity < -255)
    return makeError("disparity range must lie in [-255, 255] and span at most 256 values");
  if (params.occlusion_cost < 1 || params.occlusion_cost > 1000)
    return makeError("occlusion cost must be in 1..1000, got " + std::to_string(params.occlusion_cost));
  if (!(params.presmooth_sigma >= 0.0 && params.presmooth_sigma <= 1.5))
    return makeError("presmooth sigma must be in [0, 1.5], got " + std::to_string(params.presmooth_sigma));
  if (params.truncation < 1 || params.truncation > 765)
    return makeError("truncation must be in 1..765, got " + std::to_string(params.truncation));
  // Reached cells of one anti-diagonal lie within (nk + 2) occlusions of its
  // cheapest cell, which renormalisation resets to 0 every kRenormPeriod
  // diagonals; all of it must stay below kInf with room for unreached cells.
  const int nk = std::max(params.max_disparity, 0) - std::min(params.min_disparity, 0) + 1;
  const long bound =
      static_cast<long>(nk + 2) * params.occlusion_cost +
      static_cast<long>(kRenormPeriod + 2) * std::max(params.truncation, params.occlusion_cost);
  if (bound >= kInf / 2)
    return makeError("occlusion cost x disparity range too large for the 16-bit path costs (" +
                     std::to_string(bound) + " >= " + std::to_string(kInf / 2) + ")");
  return DpStereo(params);
}

template <int C>
void DpStereo::prepareGroup(const cv::Mat& image, int row0, bool with_range, std::uint8_t* out,
                            bool reversed) {
  // Per column: C samples and, for the left image, the C BT minima and C
  // maxima, each a vector over the group's rows. BT (1998): the sample range
  // over the half-pixel neighbourhood [x - 1/2, x + 1/2] of the linearly
  // interpolated row.
  const int w = width_;
  const int n = w * C;
  const int guard = sampleGuard(nk_);
  const int stride = (with_range ? 3 : 1) * C * kLanes;
  const int k1 = smooth_side_;
  const int k0 = 256 - 2 * k1;
  std::uint8_t* vert = smooth_row_.data();
  std::uint8_t* flat = smooth_row_.data() + n;
  for (int lane = 0; lane < kLanes; ++lane) {
    const int y = std::min(row0 + lane, image.rows - 1);
    const std::uint8_t* src = image.ptr<std::uint8_t>(y);
    if (k1 > 0) {
      // Separable 3x3 Gaussian (sigma ~0.5) in 8-bit fixed point, border
      // reflected as cv::GaussianBlur does; both passes vectorise.
      const int h = image.rows;
      const std::uint8_t* up = image.ptr<std::uint8_t>(h > 1 ? (y > 0 ? y - 1 : 1) : y);
      const std::uint8_t* down = image.ptr<std::uint8_t>(h > 1 ? (y < h - 1 ? y + 1 : h - 2) : y);
      for (int i = 0; i < n; ++i)
        vert[i] = static_cast<std::uint8_t>((k1 * (up[i] + down[i]) + k0 * src[i] + 128) >> 8);
      for (int i = C; i < n - C; ++i)
        flat[i] = static_cast<std::uint8_t>((k1 * (vert[i - C] + vert[i + C]) + k0 * vert[i] + 128) >> 8);
      for (int c = 0; c < C; ++c) {
        flat[c] = static_cast<std::uint8_t>((2 * k1 * vert[C + c] + k0 * vert[c] + 128) >> 8);
        flat[n - C + c] =
            static_cast<std::uint8_t>((2 * k1 * vert[n - 2 * C + c] + k0 * vert[n - C + c] + 128) >> 8);
      }
      src = flat;
    }
    for (int x = 0; x < w; ++x) {
      const int q = guard + (reversed ? w - 1 - x : x);
      std::uint8_t* dst = out + sz(q) * sz(stride);
      for (int c = 0; c < C; ++c) dst[c * kLanes + lane] = src[x * C + c];
    }
  }
  if (!with_range) return;
  for (int q = guard; q < guard + w; ++q) {
    std::uint8_t* dst = out + sz(q) * sz(stride);
    const std::uint8_t* prev = q > guard ? dst - stride : dst;
    const std::uint8_t* next = q < guard + w - 1 ? dst + stride : dst;
    for (int c = 0; c < C; ++c) {
      const U8v v = load<U8v>(dst + c * kLanes);
      const U8v minus = avgUp(v, load<U8v>(prev + c * kLanes));
      const U8v plus = avgUp(v, load<U8v>(next + c * kLanes));
      store(dst + (C + c) * kLanes, vmin(v, vmin(minus, plus)));
      store(dst + (2 * C + c) * kLanes, vmax(v, vmax(minus, plus)));
    }
  }
}

template <int C>
void DpStereo::computeGroup(const cv::Mat& left, const cv::Mat& right, int row0, cv::Mat& disparity,
                            cv::Mat& occluded) {
  const int w = width_;
  const int lo = lo_;
  const int hi = hi_;
  const int nk = nk_;
  const int guard = sampleGuard(nk);
  constexpr int kLeftStride = 3 * C * kLanes;
  constexpr int kRightStride = C * kLanes;
  prepareGroup<C>(left, row0, true, prep_left_.data(), false);
  prepareGroup<C>(right, row0, false, prep_right_.data(), true);

  // Three anti-diagonals of path costs, each [pad][0..pmax)[pad][pad]; a
  // cell is kLanes int16: the even-row half, then the odd-row half.
  const int diag_len = pmax_ + 3;
  std::fill(diag_.begin(), diag_.end(), kInf);
  auto diagAt = [&](int t) { return diag_.data() + sz(((t % 3) + 3) % 3 * diag_len + 1) * kLanes; };

  const I16v occ = splat(static_cast<std::int16_t>(params_.occlusion_cost));
  const I16v trunc = splat(static_cast<std::int16_t>(params_.truncation));
  const I16v inf = splat(kInf);
  const I16v two = splat(2);

  std::int32_t offset[kLanes] = {};
  std::int32_t best[kLanes];
  int best_t[kLanes];
  int best_u[kLanes];
  std::fill(best, best + kLanes, INT32_MAX);
  std::fill(best_t, best_t + kLanes, 0);
  std::fill(best_u, best_u + kLanes, 0);

  const int tmax = 2 * w;
  for (int t = 0; t <= tmax; ++t) {
    // Cells of diagonal t: k = i - j = lo + u with u = a + 2p, i + j = t.
    const int a = (t - lo) & 1;
    const int cells = (nk - a + 1) >> 1;
    std::int16_t* cur = diagAt(t);
    const std::int16_t* d1 = diagAt(t - 1);  // neighbours u - 1 at p - 1 + a, u + 1 at p + a
    const std::int16_t* d2 = diagAt(t - 2);  // same u at p
    std::uint8_t* back = back_.data() + sz(t) * sz(pmax_) * kLanes;
    const int i0 = (t + lo + a) / 2;  // i at p = 0; i grows and j shrinks by 1 per p
    const int j0 = (t - lo - a) / 2;
    const int pm0 = std::clamp((params_.min_disparity - lo - a + 1) >> 1, 0, cells);
    const int pm1 = std::clamp(((params_.max_disparity - lo - a) >> 1) + 1, pm0, cells);

    // One half of a cell: the three-move minimum (S&S 2002 §4.3), ties to
    // the match, then to the left occlusion. Returns the backtrack code.
    auto relax = [&](int p, int half, I16v match_cost) {
      const int o = p * kLanes + half * kHalf;
      const I16v mc = load<I16v>(d2 + o) + match_cost;
      const I16v lc = load<I16v>(d1 + o + (a - 1) * kLanes) + occ;
      const I16v rc = load<I16v>(d1 + o + a * kLanes) + occ;
      const I16v take_left = lc <= rc;
      const I16v oc = vmin(lc, rc);
      const I16v take_match = mc <= oc;
      store(cur + o, vmin(mc, oc));
      return ~take_match & (two + take_left);
    };
    auto storeCodes = [&](int p, I16v even, I16v odd) {
      store(back + p * kLanes, std::bit_cast<U8v>(even | static_cast<I16v>(odd << 8)));
    };
    // Occlusion moves only (cells outside [min, max] disparity).
    for (int p = 0; p < pm0; ++p) storeCodes(p, relax(p, 0, inf), relax(p, 1, inf));
    // The hot loop: BT cost of left pixel i-1 against right pixel j-1,
    // BT's one-sided dissimilarity (the right sample's distance to the left
    // row's half-pixel range; on Tsukuba + Venus it beat the symmetric min
    // of both sides, docs/anomaly.md), summed over channels and truncated.
    const std::uint8_t* lp = prep_left_.data() + sz(guard + i0 - 1) * kLeftStride;
    const std::uint8_t* rp = prep_right_.data() + sz(guard + w - j0) * kRightStride;
    for (int p = pm0; p < pm1; ++p) {
      const std::uint8_t* ls = lp + p * kLeftStride;
      const std::uint8_t* rs = rp + p * kRightStride;
      I16v cost_even{};
      I16v cost_odd{};
      for (int c = 0; c < C; ++c) {
        const U8v lmin = load<U8v>(ls + (C + c) * kLanes);
        const U8v lmax = load<U8v>(ls + (2 * C + c) * kLanes);
        const U8v r = load<U8v>(rs + c * kLanes);
        // At most one of the two differences is non-zero: OR is their max.
        const U8v d = subSat(r, lmax) | subSat(lmin, r);
        cost_even += evenRows(d);
        cost_odd += oddRows(d);
      }
      if constexpr (C == 1) {
        cost_even *= 3;
        cost_odd *= 3;
      }
      const I16v code_even = relax(p, 0, vmin(cost_even, trunc));
      storeCodes(p, code_even, relax(p, 1, vmin(cost_odd, trunc)));
    }
    for (int p = pm1; p < cells; ++p) storeCodes(p, relax(p, 0, inf), relax(p, 1, inf));
    // This buffer may have held a longer diagonal.
    store(cur + cells * kLanes, inf);
    store(cur + cells * kLanes + kHalf, inf);

    // Free borders: left pixels before the first match of a row (x < d) and
    // right pixels before it have no partner; they cost nothing.
    U8v start{};
    start += kStart;
    auto freeStart = [&](int p) {
      store(cur + p * kLanes, I16v{});
      store(cur + p * kLanes + kHalf, I16v{});
      store(back + p * kLanes, start);
    };
    if (t <= hi) freeStart((t - lo) >> 1);             // cell (i = t, j = 0)
    if (t <= -lo && t > 0) freeStart((-t - lo) >> 1);  // cell (i = 0, j = t)
    // End cells: (W, j) with j = t - W, and (i, W) with i = t - W; the rest of
    // the other row is the free border at the far end.
    for (int k : {2 * w - t, t - 2 * w}) {
      if (k < lo || k > hi || t < w) continue;
      const int u = k - lo;
      const std::int16_t* v = cur + (u >> 1) * kLanes;
      for (int lane = 0; lane < kLanes; ++lane) {
        const std::int32_t total = v[halfIndex(lane)] + offset[lane];
        if (total < best[lane]) {
          best[lane] = total;
          best_t[lane] = t;
          best_u[lane] = u;
        }
      }
      if (k == 0) break;
    }
    // Renormalise: subtract each row's minimum over the two live diagonals
    // (t and t - 1), which keeps int16 costs bounded on any width.
    if (t % kRenormPeriod == kRenormPeriod - 1) {
      std::int16_t* prev = diagAt(t - 1);
      const int prev_cells = (nk - (a ^ 1) + 1) >> 1;
      for (int half = 0; half < 2; ++half) {
        I16v m = inf;
        for (int p = 0; p < cells; ++p) m = vmin(m, load<I16v>(cur + p * kLanes + half * kHalf));
        for (int p = 0; p < prev_cells; ++p) m = vmin(m, load<I16v>(prev + p * kLanes + half * kHalf));
        for (int p = 0; p < cells; ++p) {
          std::int16_t* q = cur + p * kLanes + half * kHalf;
          store(q, load<I16v>(q) - m);
        }
        for (int p = 0; p < prev_cells; ++p) {
          std::int16_t* q = prev + p * kLanes + half * kHalf;
          store(q, load<I16v>(q) - m);
        }
        for (int i = 0; i < kHalf; ++i) offset[2 * i + half] += m[i];
      }
    }
  }

  // Backtrack all lanes together, diagonal by diagonal from the end, so the
  // codes are read in one sweep through memory.
  const int rows = std::min(kLanes, disparity.rows - row0);
  int cur_t[kLanes];
  int cur_u[kLanes];
  for (int lane = 0; lane < kLanes; ++lane) {
    cur_t[lane] = lane < rows ? best_t[lane] : -1;
    cur_u[lane] = best_u[lane];
  }
  std::int16_t* drow[kLanes] = {};
  std::uint8_t* orow[kLanes] = {};
  for (int lane = 0; lane < rows; ++lane) {
    drow[lane] = disparity.ptr<std::int16_t>(row0 + lane);
    orow[lane] = occluded.ptr<std::uint8_t>(row0 + lane);
    std::fill(drow[lane], drow[lane] + w, std::int16_t{0});
    std::fill(orow[lane], orow[lane] + w, std::uint8_t{255});
  }
  for (int t = tmax; t >= 0; --t) {
    const std::uint8_t* back = back_.data() + sz(t) * sz(pmax_) * kLanes;
    for (int lane = 0; lane < rows; ++lane) {
      if (cur_t[lane] != t) continue;
      const int u = cur_u[lane];
      const std::uint8_t code = back[(u >> 1) * kLanes + lane];
      if (code == kMatch) {
        const int k = u + lo;
        const int x = (t + k) / 2 - 1;
        drow[lane][x] = static_cast<std::int16_t>(k);
        orow[lane][x] = 0;
        cur_t[lane] = t - 2;
      } else if (code == kLeftOccluded) {
        cur_t[lane] = t - 1;
        cur_u[lane] = u - 1;
      } else if (code == kRightOccluded) {
        cur_t[lane] = t - 1;
        cur_u[lane] = u + 1;
      } else {
        cur_t[lane] = -1;
      }
    }
  }
}

void DpStereo::compute(const cv::Mat& left, const cv::Mat& right, cv::Mat& disparity, cv::Mat& occluded) {
  CV_Assert(left.type() == right.type() && left.size() == right.size());
  CV_Assert(left.type() == CV_8UC3 || left.type() == CV_8UC1);
  CV_Assert(left.cols >= 2 && left.rows >= 1);
  const int c = left.channels();
  if (left.cols != width_ || c != channels_) {
    width_ = left.cols;
    channels_ = c;
    const int guard = sampleGuard(nk_);
    const std::size_t columns = sz(width_ + 2 * guard);
    // Zeroed once: the guards are read (for garbage cells) but never written.
    prep_left_.assign(columns * sz(3 * c * kLanes), 0);
    prep_right_.assign(columns * sz(c * kLanes), 0);
    smooth_row_.assign(sz(2 * width_ * c), 0);
    diag_.assign(sz(3 * (pmax_ + 3) * kLanes), kInf);
    back_.assign(sz(2 * width_ + 1) * sz(pmax_) * kLanes, 0);
  }
  disparity.create(left.size(), CV_16SC1);
  occluded.create(left.size(), CV_8UC1);
  for (int row0 = 0; row0 < left.rows; row0 += kLanes) {
    if (c == 3)
      computeGroup<3>(left, right, row0, disparity, occluded);
    else
      computeGroup<1>(left, right, row0, disparity, occluded);
  }
}

}  // namespace vigil::dsp
